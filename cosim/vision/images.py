"""Reading and writing camera images: 8-bit greyscale PNG and PGM (binary or plain PNM).

Colour images are converted to grey (ITU-R 601 luma, Pillow's ``convert("L")``); 16-bit
images are scaled to 8 bits. An image of more than :data:`MAX_PIXELS` pixels is refused from
its header, before it is decoded (a 14000 x 14000 PNG of a few hundred kB would take 196 MB
to decode and several times that to calibrate). Anything else is refused with an
:class:`ImageError` naming the file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["ImageError", "read_grey", "write_png", "FORMATS", "MAX_PIXELS"]

# Pillow's format names of the files accepted (PNG, and the PNM family: PGM, PPM, PBM) and
# the names said to the user
FORMATS = {"PNG": "PNG", "PPM": "PGM"}

# Largest image read [pixels]: an 8K sensor (7680 x 4320 = 33.2 megapixels) fits. Below
# Pillow's own decompression-bomb limits (89 and 179 megapixels), which thus never apply.
MAX_PIXELS = 40_000_000


class ImageError(Exception):
    """An image file that is missing, unreadable or not a PNG or PGM image."""


def read_grey(path) -> np.ndarray:
    """The image in ``path`` as a uint8 array (height, width) of grey levels."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.exists():
        raise ImageError(f"{path}: no such file")
    if path.is_dir():
        raise ImageError(f"{path}: is a directory, not a PNG or PGM image")
    if not path.is_file():  # a device or a pipe could be endless
        raise ImageError(f"{path}: not a regular file, not a PNG or PGM image")
    _check_size(path)
    kind = "PNG or PGM"
    try:
        with Image.open(path, formats=list(FORMATS)) as image:
            kind = FORMATS[image.format]
            image.load()
            return _to_grey(image)
    except UnidentifiedImageError:
        raise ImageError(f"{path}: {_other_format(path)}") from None
    except (OSError, SyntaxError, ValueError) as error:  # truncated or corrupt files
        raise ImageError(f"{path}: unreadable {kind} image ({error})") from None


def _other_format(path: Path) -> str:
    """What a file that is not a PNG or PGM image is, for the message: the format Pillow
    knows it by, without decoding it (Pillow's size checks, a warning or an error for a huge
    image of another format, are beside the point then), or how the file starts."""
    import warnings

    from PIL import Image, UnidentifiedImageError

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            with Image.open(path) as image:
                return f"a {image.format} image, not a PNG or PGM image"
        except Image.DecompressionBombError:
            return "an image of another format (too large for Pillow to open), not a PNG or PGM image"
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
            with path.open("rb") as handle:
                head = handle.read(16)
            return "not a PNG or PGM image (" + ("an empty file" if not head else f"starts with {head!r}") + ")"


def _check_size(path: Path) -> None:
    """Refuse an image of more than MAX_PIXELS pixels from its header (Pillow's PNG and PNM
    readers parse only the header when the image is opened, and do not check its size)."""
    from PIL import PngImagePlugin, PpmImagePlugin

    for reader in (PngImagePlugin.PngImageFile, PpmImagePlugin.PpmImageFile):
        try:
            with reader(path) as header:
                width, height = header.size
        except (OSError, SyntaxError, ValueError, IndexError, TypeError):
            continue  # not this format (or a broken header, which Image.open reports)
        if width * height > MAX_PIXELS:
            raise ImageError(f"{path}: {width} x {height} pixels ({width * height / 1e6:.1f} megapixels), more than "
                             f"the {MAX_PIXELS / 1e6:g} megapixels an image may have")
        return


def _to_grey(image) -> np.ndarray:
    mode = image.mode
    if mode in ("I;16", "I;16B", "I;16L", "I"):
        # 16-bit PNG, or PGM with a maxval above 255 (which Pillow scales to 0..65535)
        values = np.asarray(image, dtype=np.float64)
        return np.clip(np.rint(values * (255.0 / 65535.0)), 0, 255).astype(np.uint8)
    if mode == "F":
        return np.clip(np.rint(np.asarray(image, dtype=np.float64)), 0, 255).astype(np.uint8)
    if mode in ("RGBA", "LA", "PA") or (mode == "P" and "transparency" in image.info):
        image = image.convert("RGBA").convert("RGB")  # drop the alpha channel
    if mode != "L":
        image = image.convert("L")
    return np.array(image, dtype=np.uint8)


def write_png(path, array) -> Path:
    """Write a uint8 array (height, width) grey or (height, width, 3) RGB as a PNG file
    (whole or not at all: :func:`ip3d.cosim.files.atomic_write`, which raises
    :class:`ip3d.cosim.files.OutputError` when the file cannot be written)."""
    from PIL import Image

    from ip3d.cosim.files import atomic_write

    path = Path(path)
    array = np.asarray(array)
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] not in (3, 4)) or array.size == 0:
        raise ImageError(f"{path}: cannot write an array of shape {array.shape} as an image")
    if array.dtype != np.uint8:
        if not np.issubdtype(array.dtype, np.number) or np.nanmin(array) < 0 or np.nanmax(array) > 255:
            raise ImageError(f"{path}: image values must be grey levels 0..255 (got {array.dtype})")
        array = np.rint(array).astype(np.uint8)
    with atomic_write(path, "image") as partial:
        Image.fromarray(array).save(partial, format="PNG")
    return path
