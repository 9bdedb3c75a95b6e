"""Camera calibration from an image of the 49-circle sheet (paper section 7).

The sheet is black with 7 rows of 7 white circles, ``pitch`` (2.5 cm) apart, laid in the
plane of the sphere (z = 0), its centre circle at the world origin. The paper's inverted
pinhole model maps image coordinates (U right, V down, in pixels, origin at the centre of
the top-left pixel) to world coordinates on that plane, in metres::

    X = (N_XU U + N_XV V + N_X) / (D_U U + D_V V + 1)
    Y = (N_YU U + N_YV V + N_Y) / (D_U U + D_V V + 1)

a plane-to-plane homography with 8 unknowns. :func:`calibrate` finds the circle centres
(:func:`find_circles`), orders them into the 7 x 7 grid (:func:`order_grid`) and fits the 8
parameters (:func:`fit`): a linear estimate, then nonlinear least squares on the residuals in
the sheet plane.

Grid labelling and the world axes. The sheet has no orientation mark, so a turn of the sheet
by 90, 180 or 270 degrees gives the same image. The labelling chosen is the one whose
world x axis appears closest to the image's +U direction (the camera's nominal orientation:
world x to the image right, world y to the image top). Row ``r`` (0 at the top) and column
``c`` (0 at the left) of that labelling sit at ``X = (c - 3) pitch, Y = (3 - r) pitch``. So
the sheet must be laid with its rows along the table's x axis, and the camera mounted so
that the table's x axis appears within 45 degrees of the image's rows; otherwise the world
axes come out turned by a multiple of 90 degrees. A mirrored image (a camera looking up, or
a flipped frame) cannot be told apart either: the world y axis is always taken 90 degrees
counter-clockwise of the x axis as seen on the screen.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

__all__ = ["Calibration", "CalibrationError", "GRID", "PARAMETERS", "calibrate", "find_circles",
           "order_grid", "fit", "grid_world", "check_pitch", "otsu_threshold", "render_example", "write_overlay",
           "average_frames"]

GRID = 7  # circles per row and per column
NEED = GRID * GRID
PARAMETERS = ("N_XU", "N_XV", "N_X", "N_YU", "N_YV", "N_Y", "D_U", "D_V")

SATURATED_FRACTION = 0.25  # more pixels than this at 255: an overexposed image
MIN_CONTRAST = 32  # grey levels between the darkest and brightest 0.05 % of the pixels
MIN_AREA = 4  # [px] smaller bright blobs are noise specks
SPECK_FRACTION = 0.1  # ... and so are blobs below this fraction of the typical blob's area
MAX_GRID_ERROR = 0.3  # [grid spacings] largest distance of a centre from its grid position


class CalibrationError(Exception):
    """The image does not show the calibration sheet usably, or a calibration file is bad."""


@dataclass
class Calibration:
    """The 8 parameters of the inverted pinhole model (world metres, image pixels) and the
    quality of the fit: RMS and largest distance [mm] in the sheet plane between the circles'
    true positions and those mapped from their image centres."""

    N_XU: float
    N_XV: float
    N_X: float
    N_YU: float
    N_YV: float
    N_Y: float
    D_U: float
    D_V: float
    rms_mm: float = math.nan
    max_mm: float = math.nan
    image: str = ""
    pitch_m: float = 0.025
    # image centres (7, 7, 2) [px] of the circles, by grid row and column (not in the JSON)
    centres: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def parameters(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in PARAMETERS])

    @property
    def homography(self) -> np.ndarray:
        """3 x 3 matrix ``H`` with ``[X, Y, 1] ~ H [U, V, 1]``."""
        return np.array([[self.N_XU, self.N_XV, self.N_X], [self.N_YU, self.N_YV, self.N_Y],
                         [self.D_U, self.D_V, 1.0]])

    def to_world(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates (X, Y) [m] in the sheet plane of image points (u, v) [px]
        (arrays of any matching shape)."""
        if isinstance(u, float) and isinstance(v, float):  # one point (a camera frame's): scalar arithmetic,
            d = self.D_U * u + self.D_V * v + 1.0  # the same operations, without the arrays' overhead
            return (np.float64((self.N_XU * u + self.N_XV * v + self.N_X) / d),
                    np.float64((self.N_YU * u + self.N_YV * v + self.N_Y) / d))
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        d = self.D_U * u + self.D_V * v + 1.0
        return (self.N_XU * u + self.N_XV * v + self.N_X) / d, (self.N_YU * u + self.N_YV * v + self.N_Y) / d

    def to_image(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Image coordinates (U, V) [px] of points (x, y) [m] in the sheet plane (the inverse)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        G = np.linalg.inv(self.homography)
        w = G[2, 0] * x + G[2, 1] * y + G[2, 2]
        return (G[0, 0] * x + G[0, 1] * y + G[0, 2]) / w, (G[1, 0] * x + G[1, 1] * y + G[1, 2]) / w

    def to_json(self) -> dict:
        """The calibration as a JSON object (the 8 parameters, rms_mm, max_mm, image, pitch_m)."""
        data = {name: float(getattr(self, name)) for name in PARAMETERS}
        for name in ("rms_mm", "max_mm"):
            value = float(getattr(self, name))
            data[name] = value if math.isfinite(value) else None
        data["image"] = str(self.image)
        data["pitch_m"] = float(self.pitch_m)
        return data

    def save(self, path) -> Path:
        """Write the JSON file (whole or not at all; :class:`ip3d.cosim.files.OutputError` when it
        cannot be written)."""
        from ip3d.cosim.files import atomic_write

        path = Path(path)
        with atomic_write(path, "calibration") as partial:
            partial.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        return path

    @classmethod
    def from_json(cls, path) -> "Calibration":
        """Read a calibration file written by :meth:`save` (or by hand: the 8 parameters are
        required; rms_mm, max_mm, image and pitch_m are optional)."""
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise CalibrationError(f"{path}: no such calibration file") from None
        except (OSError, UnicodeDecodeError) as error:
            raise CalibrationError(f"{path}: cannot read the calibration ({error})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise CalibrationError(f"{path}: not valid JSON (line {error.lineno}, column {error.colno}: "
                                   f"{error.msg})") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data, source: str = "calibration") -> "Calibration":
        if not isinstance(data, dict):
            raise CalibrationError(f"{source}: expected a JSON object of the calibration fields, "
                                   f"got {type(data).__name__}")
        known = [f.name for f in fields(cls) if f.name != "centres"]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise CalibrationError(f"{source}: unknown field {unknown[0]!r} (the fields are {', '.join(known)})")
        values = {}
        for name in PARAMETERS:
            if name not in data:
                raise CalibrationError(f"{source}: missing field {name!r}")
            values[name] = _number(data[name], name, source)
        for name in ("rms_mm", "max_mm"):
            if data.get(name) is not None:
                values[name] = _number(data[name], name, source)
                if values[name] < 0:
                    raise CalibrationError(f"{source}: field {name!r} must not be negative, got {data[name]!r}")
        if "image" in data:
            if not isinstance(data["image"], str):
                raise CalibrationError(f"{source}: field 'image' must be a string, got {data['image']!r}")
            values["image"] = data["image"]
        if "pitch_m" in data:
            values["pitch_m"] = _number(data["pitch_m"], "pitch_m", source)
            if values["pitch_m"] <= 0:
                raise CalibrationError(f"{source}: field 'pitch_m' must be positive, got {data['pitch_m']!r}")
        return cls(**values)


def _number(value, name, source) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CalibrationError(f"{source}: field {name!r} must be a finite number, got {value!r}")
    return float(value)


# --- finding the circles ---------------------------------------------------------------

def otsu_threshold(image) -> int:
    """Otsu's threshold of a uint8 image: pixels above it are the bright class. Where the
    between-class variance is flat (an empty gap in the histogram) the middle of the gap."""
    hist = np.bincount(np.asarray(image, dtype=np.uint8).ravel(), minlength=256).astype(float)
    p = hist / hist.sum()
    omega = np.cumsum(p)
    mu = np.cumsum(p * np.arange(256))
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mu[-1] * omega - mu) ** 2 / (omega * (1 - omega))
    between[~np.isfinite(between)] = 0
    best = np.flatnonzero(between >= between.max() * (1 - 1e-12))
    return int((best[0] + best[-1]) // 2)


def _check_exposure(image: np.ndarray) -> None:
    if image.ndim != 2 or image.size == 0:
        raise CalibrationError(f"expected a greyscale image (height x width), got an array of shape {image.shape}")
    saturated = np.count_nonzero(image >= 255) / image.size
    if saturated > SATURATED_FRACTION:
        raise CalibrationError(f"saturated image ({100 * saturated:.0f} % of pixels at 255): "
                               "reduce the exposure, the gain or the lighting")
    lo, hi = np.percentile(image, [0.05, 99.95])
    if hi - lo < MIN_CONTRAST:
        raise CalibrationError(f"blank image (99.9 % of the pixels within {hi - lo:.0f} grey levels, {lo:.0f} to "
                               f"{hi:.0f}): no calibration sheet in view, or the lens is covered")


@dataclass
class _Blobs:
    centres: np.ndarray  # (n, 2) U, V [px]
    areas: np.ndarray  # (n,) [px]
    border_areas: np.ndarray  # areas of the bright blobs touching the image border (ignored)
    threshold: int


def _bright_blobs(image: np.ndarray) -> _Blobs:
    """Bright connected blobs not touching the image border, with intensity-weighted
    centroids. Blobs touching the border are the table around the sheet (when it is lighter
    than the sheet) or circles cut by the border; both are left out."""
    from scipy import ndimage

    threshold = otsu_threshold(image)
    bright = image > threshold
    labels, count = ndimage.label(bright, structure=np.ones((3, 3), dtype=bool))
    areas = np.bincount(labels.ravel(), minlength=count + 1)
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    on_border = np.zeros(count + 1, dtype=bool)
    on_border[edge] = True
    on_border[0] = False
    candidates = np.flatnonzero((areas >= MIN_AREA) & ~on_border)
    candidates = candidates[candidates > 0]
    if len(candidates):
        typical = np.median(areas[candidates])
        candidates = candidates[areas[candidates] >= SPECK_FRACTION * typical]
    slices = ndimage.find_objects(labels)
    height, width = image.shape
    centres = np.empty((len(candidates), 2))
    dilate = np.ones((3, 3), dtype=bool)
    for n, k in enumerate(candidates):
        rows, cols = slices[k - 1]
        r0, r1 = max(rows.start - 2, 0), min(rows.stop + 2, height)
        c0, c1 = max(cols.start - 2, 0), min(cols.stop + 2, width)
        window = image[r0:r1, c0:c1].astype(float)
        own = labels[r0:r1, c0:c1] == k
        mask = ndimage.binary_dilation(own, structure=dilate) & ((labels[r0:r1, c0:c1] == 0) | own)
        around = window[(labels[r0:r1, c0:c1] == 0) & ~mask]
        background = np.median(around) if around.size else float(threshold) / 2
        weight = np.clip(window - background, 0, None) * mask
        total = weight.sum()
        vv, uu = np.mgrid[r0:r1, c0:c1]
        centres[n] = (weight * uu).sum() / total, (weight * vv).sum() / total
    border = np.flatnonzero(on_border)
    return _Blobs(centres, areas[candidates].astype(float), areas[border].astype(float), threshold)


def find_circles(image) -> np.ndarray:
    """Image centres (49, 2) [px] of the sheet's circles, in no particular order.

    The threshold is Otsu's from the image histogram; bright blobs of connected pixels above
    it, not touching the image border and not tiny noise specks, are the circles; each centre
    is the intensity-weighted centroid (above the local background) over the blob and a
    1-pixel ring around it, which takes in the anti-aliased edge.

    Raises :class:`CalibrationError` for a saturated or blank image, fewer than 49 circles
    or more than 49 bright blobs, saying what was found.
    """
    image = np.asarray(image)
    if image.dtype != np.uint8:
        image = np.clip(np.rint(image.astype(float)), 0, 255).astype(np.uint8)
    _check_exposure(image)
    blobs = _bright_blobs(image)
    n = len(blobs.centres)
    if n < NEED:
        message = f"found {n} circle{'s' * (n != 1)}, need {NEED}"
        if n:
            cut = np.count_nonzero(blobs.border_areas <= 2 * np.max(blobs.areas))
            if cut:
                message += f" ({cut} more bright blob{'s' if cut > 1 else ''} touching the image border were ignored)"
        raise CalibrationError(message + ": the whole sheet must be in view, evenly lit and not covered")
    if n > NEED:
        raise CalibrationError(_extra_blobs_message(blobs))
    return blobs.centres


def _extra_blobs_message(blobs: _Blobs) -> str:
    """Which blobs are most likely not circles: those whose area is furthest (by ratio) from
    the typical area; reported largest first."""
    n = len(blobs.centres)
    typical = np.median(blobs.areas)
    oddness = np.abs(np.log(blobs.areas / typical))
    extras = np.argsort(-oddness, kind="stable")[:n - NEED]
    extras = extras[np.argsort(-blobs.areas[extras], kind="stable")]

    def where(k):
        u, v = blobs.centres[k]
        return f"U={u:.1f}, V={v:.1f}, {blobs.areas[k]:.0f} px"

    text = (f"found {n} bright blobs: {n - NEED} more than the {NEED} circles (largest extra at {where(extras[0])}")
    if len(extras) > 1:
        text += "; others at " + "; ".join(where(k) for k in extras[1:5]) + ("; ..." if len(extras) > 5 else "")
    return text + f"; the circles are about {typical:.0f} px): remove bright objects or reflections on and around the sheet"


# --- ordering the grid -----------------------------------------------------------------

def _homography(src, dst) -> np.ndarray:
    """3 x 3 H with dst ~ H src (DLT with Hartley normalisation), src, dst (n >= 4, 2)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    Ts, Td = _normaliser(src), _normaliser(dst)
    s = _apply(Ts, src)
    d = _apply(Td, dst)
    zero, one = np.zeros(len(s)), np.ones(len(s))
    rows_x = np.stack([s[:, 0], s[:, 1], one, zero, zero, zero, -s[:, 0] * d[:, 0], -s[:, 1] * d[:, 0], -d[:, 0]], 1)
    rows_y = np.stack([zero, zero, zero, s[:, 0], s[:, 1], one, -s[:, 0] * d[:, 1], -s[:, 1] * d[:, 1], -d[:, 1]], 1)
    _, _, vt = np.linalg.svd(np.vstack([rows_x, rows_y]))
    H = np.linalg.inv(Td) @ vt[-1].reshape(3, 3) @ Ts
    return H / H[2, 2] if abs(H[2, 2]) > 1e-12 * np.abs(H).max() else H


def _normaliser(points) -> np.ndarray:
    mean = points.mean(axis=0)
    spread = np.sqrt(((points - mean) ** 2).sum(axis=1).mean())
    scale = math.sqrt(2) / spread if spread > 0 else 1.0
    return np.array([[scale, 0, -scale * mean[0]], [0, scale, -scale * mean[1]], [0, 0, 1.0]])


def _apply(H, points) -> np.ndarray:
    p = np.asarray(points, float) @ H[:, :2].T + H[:, 2]
    return p[:, :2] / p[:, 2:3]


_NODES = np.array([(c, r) for r in range(GRID) for c in range(GRID)], dtype=float)  # (col, row), row-major


def order_grid(centres) -> np.ndarray:
    """Indices (7, 7) into ``centres`` (49, 2) by grid row (top first) and column (left first)
    of the labelling described in the module docstring, for any rotation of the sheet in the
    image and any perspective.

    The four corners of the grid are the hull vertices with the sharpest turns; a homography
    from the grid's corners to them predicts every circle, each circle goes to the nearest
    prediction, and the homography is refitted to all 49 until the assignment settles.
    """
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(centres, dtype=float)
    if points.shape != (NEED, 2):
        raise CalibrationError(f"need the {NEED} circle centres to order the grid, got an array of shape {points.shape}")
    try:
        hull = ConvexHull(points).vertices  # counter-clockwise in (U, V), as the grid in (col, row)
    except QhullError:
        raise CalibrationError(f"could not order the {NEED} circles into a {GRID} x {GRID} grid: they lie on a line") from None
    if len(hull) < 4:
        raise CalibrationError(f"could not order the {NEED} circles into a {GRID} x {GRID} grid: "
                               f"their outline has only {len(hull)} corners")
    ring = points[hull]
    incoming = ring - np.roll(ring, 1, axis=0)
    outgoing = np.roll(ring, -1, axis=0) - ring
    turn = np.abs(np.arctan2(incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0],
                             (incoming * outgoing).sum(axis=1)))
    corners = ring[np.sort(np.argsort(-turn)[:4])]
    last = GRID - 1
    H = _homography([(0, 0), (last, 0), (last, last), (0, last)], corners)
    assigned = None
    for _ in range(10):
        predicted = _apply(H, _NODES)
        distance = np.linalg.norm(predicted[:, None, :] - points[None, :, :], axis=2)
        nearest = distance.argmin(axis=1)
        if np.array_equal(nearest, assigned):
            break
        assigned = nearest
        if len(np.unique(assigned)) < NEED:
            break
        H = _homography(_NODES, points[assigned])
    if len(np.unique(assigned)) < NEED:
        lonely = np.setdiff1d(np.arange(NEED), assigned)[0]
        u, v = points[lonely]
        raise CalibrationError(f"could not order the {NEED} circles into a {GRID} x {GRID} grid: the circle at "
                               f"U={u:.1f}, V={v:.1f} is no grid position's nearest; the circles must form a "
                               f"square grid seen from above (too much perspective or lens distortion?)")
    # each circle must be near its grid position, in units of the local grid spacing there
    predicted = _apply(H, _NODES)
    step = np.linalg.norm(_apply(H, _NODES + [0.5, 0.0]) - _apply(H, _NODES - [0.5, 0.0]), axis=1)
    error = np.linalg.norm(points[assigned] - predicted, axis=1) / step
    worst = int(error.argmax())
    if error[worst] > MAX_GRID_ERROR:
        u, v = points[assigned[worst]]
        raise CalibrationError(f"could not order the {NEED} circles into a {GRID} x {GRID} grid: the circle at "
                               f"U={u:.1f}, V={v:.1f} is {error[worst]:.2f} grid spacings from its grid position "
                               f"(more than {MAX_GRID_ERROR}); the circles must form a square grid seen from above")
    grid = assigned.reshape(GRID, GRID)
    # the sheet's four-fold symmetry: take the turn whose +column direction is closest to +U
    best = None
    for k in range(4):
        candidate = np.rot90(grid, k)
        along = (points[candidate[:, -1]] - points[candidate[:, 0]]).sum(axis=0)
        angle = abs(math.atan2(along[1], along[0]))
        if best is None or angle < best[0] - 1e-9:
            best = (angle, candidate)
    return np.ascontiguousarray(best[1])


def grid_world(pitch: float = 0.025) -> np.ndarray:
    """World coordinates (7, 7, 2) [m] of the circles by grid row and column:
    ``X = (c - 3) pitch``, ``Y = (3 - r) pitch``."""
    k = np.arange(GRID) - (GRID - 1) / 2
    X, Y = np.meshgrid(k * pitch, -k * pitch)
    return np.stack([X, Y], axis=-1)


# --- fitting ---------------------------------------------------------------------------

def fit(image_points, world_points) -> Calibration:
    """The 8 parameters mapping image points (n, 2) [px] to world points (n, 2) [m]: the
    linear estimate (the model's equations multiplied out by the denominator, in normalised
    coordinates), then nonlinear least squares on the residuals in the world plane."""
    from scipy.optimize import least_squares

    uv = np.asarray(image_points, dtype=float)
    xy = np.asarray(world_points, dtype=float)
    if uv.shape != xy.shape or uv.ndim != 2 or uv.shape[1] != 2:
        raise CalibrationError(f"image and world points must both be (n, 2), got {uv.shape} and {xy.shape}")
    if len(uv) < 4:
        raise CalibrationError(f"need at least 4 points to fit the 8 parameters, got {len(uv)}")
    if not (np.all(np.isfinite(uv)) and np.all(np.isfinite(xy))):
        raise CalibrationError("the calibration points are not all finite")
    Ti, Tw = _normaliser(uv), _normaliser(xy)
    s, w = _apply(Ti, uv), _apply(Tw, xy)
    # linear: X (D_U U + D_V V + 1) = N_XU U + N_XV V + N_X, and the same for Y
    zero, one = np.zeros(len(s)), np.ones(len(s))
    A = np.vstack([np.stack([s[:, 0], s[:, 1], one, zero, zero, zero, -s[:, 0] * w[:, 0], -s[:, 1] * w[:, 0]], 1),
                   np.stack([zero, zero, zero, s[:, 0], s[:, 1], one, -s[:, 0] * w[:, 1], -s[:, 1] * w[:, 1]], 1)])
    b = np.concatenate([w[:, 0], w[:, 1]])
    linear, *_ = np.linalg.lstsq(A, b, rcond=None)
    if np.linalg.matrix_rank(A) < 8:
        raise CalibrationError("the calibration points do not determine the 8 parameters (collinear points?)")

    def residuals(h):
        d = h[6] * s[:, 0] + h[7] * s[:, 1] + 1.0
        return np.concatenate([(h[0] * s[:, 0] + h[1] * s[:, 1] + h[2]) / d - w[:, 0],
                               (h[3] * s[:, 0] + h[4] * s[:, 1] + h[5]) / d - w[:, 1]])

    solution = least_squares(residuals, linear, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    Hn = np.append(solution.x, 1.0).reshape(3, 3)
    H = np.linalg.inv(Tw) @ Hn @ Ti
    if abs(H[2, 2]) < 1e-12 * np.abs(H).max():
        raise CalibrationError("the fitted mapping sends the top-left pixel to infinity; not a camera looking at the sheet")
    H = H / H[2, 2]
    calibration = Calibration(*H.ravel()[:8])
    X, Y = calibration.to_world(uv[:, 0], uv[:, 1])
    miss = np.hypot(X - xy[:, 0], Y - xy[:, 1]) * 1000
    calibration.rms_mm = float(np.sqrt(np.mean(miss ** 2)))
    calibration.max_mm = float(miss.max())
    return calibration


def check_pitch(pitch) -> float:
    """The circles' spacing [m] if it is a positive finite length, else CalibrationError."""
    if isinstance(pitch, bool) or not (isinstance(pitch, (int, float)) and math.isfinite(pitch) and pitch > 0):
        raise CalibrationError(f"the circle pitch must be a positive length in metres, got {pitch!r}")
    return float(pitch)


def calibrate(image, pitch: float = 0.025, name: str | None = None) -> Calibration:
    """Calibrate from an image of the sheet: a uint8 array (height, width) or the path of a
    PNG or PGM file. ``pitch`` [m] is the circles' spacing; ``name`` goes in the result's
    ``image`` field (default: the path, if one was given)."""
    check_pitch(pitch)
    if isinstance(image, (str, Path)):
        from ip3d.cosim.vision.images import read_grey

        name = str(image) if name is None else name
        image = read_grey(image)
    centres = find_circles(image)
    grid = order_grid(centres)
    ordered = centres[grid]
    calibration = fit(ordered.reshape(-1, 2), grid_world(pitch).reshape(-1, 2))
    calibration.image = name or ""
    calibration.pitch_m = float(pitch)
    calibration.centres = ordered
    return calibration


def average_frames(frames) -> np.ndarray:
    """The mean of camera frames (uint8 arrays of one shape), rounded to uint8.

    Averaging N frames divides the sensor noise by sqrt(N) before the circles are found.
    Frames of different sizes are a CalibrationError (the source changed under us).
    """
    frames = [np.asarray(frame) for frame in frames]
    if not frames:
        raise CalibrationError("no frames to average")
    shapes = sorted({frame.shape for frame in frames})
    if len(shapes) > 1 or frames[0].ndim != 2:
        raise CalibrationError(f"the frames are not grey images of one size (shapes {', '.join(map(str, shapes))})")
    total = np.zeros(frames[0].shape, dtype=np.float64)
    for frame in frames:
        total += frame
    return np.clip(np.rint(total / len(frames)), 0, 255).astype(np.uint8)


# --- pictures --------------------------------------------------------------------------

def write_overlay(path, image, calibration: Calibration) -> Path:
    """A PNG of the sheet's part of the image with the detected centres, their grid indices
    (row, column) and the world axes X and Y from the centre circle (whole or not at all;
    :class:`ip3d.cosim.files.OutputError` when it cannot be written)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ip3d.cosim.files import atomic_write

    path = Path(path)
    image = np.asarray(image)
    centres = calibration.centres
    if centres is None:
        raise CalibrationError("the calibration has no detected centres to draw (calibrate an image first)")
    flat = centres.reshape(-1, 2)
    spacing = np.median(np.linalg.norm(np.diff(centres, axis=1), axis=2))
    margin = 1.5 * spacing
    height, width = image.shape[:2]
    u0, v0 = np.maximum(np.floor(flat.min(axis=0) - margin).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(flat.max(axis=0) + margin).astype(int) + 1, [width, height])
    zoom = float(np.clip(60.0 / max(spacing, 1e-6), 1.0, 1600.0 / max(u1 - u0, v1 - v0)))
    dpi = 100
    figure = plt.figure(figsize=((u1 - u0) * zoom / dpi + 1.0, (v1 - v0) * zoom / dpi + 1.0), dpi=dpi)
    axes = figure.add_axes((0.08, 0.06, 0.9, 0.88))
    axes.imshow(image[v0:v1, u0:u1], cmap="gray", vmin=0, vmax=255, interpolation="nearest",
                extent=(u0 - 0.5, u1 - 0.5, v1 - 0.5, v0 - 0.5))
    axes.plot(flat[:, 0], flat[:, 1], "+", color="red", markersize=8, markeredgewidth=1.2)
    for r in range(GRID):
        for c in range(GRID):
            u, v = centres[r, c]
            axes.text(u + 0.12 * spacing, v - 0.12 * spacing, f"{r},{c}", color="yellow", fontsize=7,
                      ha="left", va="bottom")
    middle = GRID // 2
    origin = centres[middle, middle]
    for label, target in (("X", centres[middle, middle + 2]), ("Y", centres[middle - 2, middle])):
        axes.annotate("", xy=target, xytext=origin, arrowprops=dict(arrowstyle="->", color="cyan", lw=1.5))
        axes.text(*(origin + 1.2 * (target - origin)), label, color="cyan", fontsize=11, fontweight="bold",
                  ha="center", va="center")
    axes.set_xlim(u0 - 0.5, u1 - 0.5)
    axes.set_ylim(v1 - 0.5, v0 - 0.5)
    axes.set_xlabel("U [px]")
    axes.set_ylabel("V [px]")
    title = f"{calibration.image or 'calibration'}: RMS {calibration.rms_mm:.3f} mm, largest {calibration.max_mm:.3f} mm"
    axes.set_title(title, fontsize=9)
    try:
        with atomic_write(path, "overlay") as partial:
            figure.savefig(partial, format="png", dpi=dpi)
    finally:
        plt.close(figure)
    return path


def example_camera():
    """The camera of :func:`render_example`: the default camera turned by 12 degrees, tilted
    by 3 and -2 degrees and a little off the z axis, with sensor noise."""
    from ip3d.cosim.vision.camera import Camera, rotation

    return Camera(R=rotation(12.0, 3.0, -2.0), position=np.array([0.01, -0.015, 1.2]))


def render_example(path, seed: int = 7) -> Path:
    """Write a rendered image of the calibration sheet (as a camera of the rig would see it)
    to ``path`` as PNG, to try ``ip3d calibrate`` without a rig."""
    from ip3d.cosim.vision.images import write_png
    from ip3d.cosim.vision.render import render_calibration_sheet

    image = render_calibration_sheet(example_camera(), rng=np.random.default_rng(seed))
    return write_png(path, image)
