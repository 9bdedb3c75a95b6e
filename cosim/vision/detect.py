"""Finding the white sphere in a frame, with sub-pixel accuracy.

Two modes, as a tracker on a camera stream uses them:

- **full search**: scan every few rows and columns of the frame (scan lines) for pixels
  brighter than a threshold, take the brightest compact blob as the candidate;
- **tracking**: search only a window around the last position; fall back to the full
  search when the sphere is not there.

The centre is then refined in a window around the candidate: the background level is the
median of the window's border (so uneven lighting does not bias it), each pixel's weight
is its coverage estimate ``clip((I - background) / (reference - background), 0, 1)`` over
the blob and its one-pixel rim, and the centre is the weighted centroid. Not finding the
sphere is a result (``found=False`` with a reason), never an exception and never a stale
position passed on as fresh.

A blob whose outline is partly not circular (a partly occluded sphere) is located by a
robust (RANSAC) circle fit of the round part of its outline instead.

Limits (documented in docs/vision.md): occlusion of more than about half the outline is
not recovered; glare saturates pixels, which the clipped weights absorb; the centroid
of the silhouette differs from the projection of the sphere's centre by a second-order
perspective term (about 0.01 px at 20 cm off axis with the default camera).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Detection", "SphereDetector", "detect_sphere"]


@dataclass(frozen=True)
class Detection:
    """Result of one detection. ``u``, ``v`` [px] are NaN when ``found`` is False."""

    found: bool
    u: float = float("nan")
    v: float = float("nan")
    area_px: float = 0.0
    mode: str = ""  # "tracking" or "full"
    reason: str = ""


class SphereDetector:
    """Sphere detector with tracking.

    Parameters
    ----------
    expected_radius_px : float
        Rough radius of the sphere's image [px] (sets the windows and area limits).
    threshold : float or None
        Grey level separating sphere from background (default: halfway between the frame's
        median and its maximum).
    track_window_px : float
        Half-size of the tracking window [px] around the last position.
    scan_step : int
        Spacing of the scan lines of the full search [px].

    The first detector of a process loads the compiled kernels (compiles them, the first
    time in a checkout): a detection in a real-time loop never pays for that.
    """

    def __init__(self, expected_radius_px: float = 12.0, threshold: float | None = None,
                 track_window_px: float = 40.0, scan_step: int = 4):
        if expected_radius_px <= 0:
            raise ValueError(f"expected_radius_px must be > 0, got {expected_radius_px}")
        self.radius = float(expected_radius_px)
        self.threshold = threshold
        self.track_window = int(np.ceil(track_window_px))
        self.scan_step = max(1, int(min(scan_step, self.radius)))
        self.last: tuple[float, float] | None = None
        _warm_up()

    def reset(self) -> None:
        self.last = None

    def detect(self, image: np.ndarray) -> Detection:
        """Find the sphere in ``image`` (2-D uint8 array of any size)."""
        if image.ndim != 2:
            return Detection(False, reason=f"expected a 2-D greyscale frame, got shape {image.shape}")
        result = None
        if self.last is not None:
            result = self._search(image, self._window(image, self.last, self.track_window), "tracking")
        if result is None or not result.found:
            result = self._full_search(image)
        self.last = (result.u, result.v) if result.found else None
        return result

    # ---- searches ----
    def _full_search(self, image) -> Detection:
        s = self.scan_step
        coarse = image[s // 2::s, s // 2::s]
        if coarse.size == 0:
            return Detection(False, mode="full", reason="frame too small")
        # the scan lines' median and brightest pixel (the candidate, the first in raster order), the frame's maximum
        median, brightest, row, col, peak = _kernel("_scan_kernel")(image, s, image.dtype == np.uint8)
        if peak - median < 40:
            return Detection(False, mode="full", reason=f"no bright object (max {peak:.0f}, background {median:.0f})")
        threshold = self.threshold if self.threshold is not None else median + 0.5 * (peak - median)
        if not brightest > threshold:
            return Detection(False, mode="full", reason="no pixel above the threshold on the scan lines")
        centre = (int(col) * s + s // 2, int(row) * s + s // 2)
        return self._search(image, self._window(image, centre, int(3 * self.radius) + s), "full", threshold)

    @staticmethod
    def _window(image, centre, half):
        u, v = centre
        h, w = image.shape
        u0, v0 = max(int(u) - half, 0), max(int(v) - half, 0)
        u1, v1 = min(int(u) + half + 1, w), min(int(v) + half + 1, h)
        return u0, u1, v0, v1

    def _search(self, image, window, mode, threshold=None) -> Detection:
        u0, u1, v0, v1 = window
        if u1 - u0 < 3 or v1 - v0 < 3:
            return Detection(False, mode=mode, reason="search window outside the frame")
        patch = image[v0:v1, u0:u1]
        if patch.dtype != np.uint8:  # OpenCV's kernels below take 8-bit frames; others as float
            patch = patch.astype(np.float32)
        rows, cols = patch.shape
        background, peak = _kernel("_levels_kernel")(patch, np.empty(2 * (rows + cols), dtype=patch.dtype))
        if peak - background < 40:
            return Detection(False, mode=mode, reason=f"no bright object in the window (max {peak:.0f}, "
                                                      f"background {background:.0f})")
        level = threshold if threshold is not None else background + 0.5 * (peak - background)
        labels = np.empty((rows, cols), dtype=np.int32)
        count, best, area, x0, y0, w, h = _kernel("_components_kernel")(patch, float(level), labels,
                                                                         np.empty((rows * cols, 2), dtype=np.int64))
        if count == 0:
            return Detection(False, mode=mode, reason="nothing above the threshold")
        expected = np.pi * self.radius ** 2
        if area < 0.15 * expected or area > 6.0 * expected:
            return Detection(False, mode=mode, area_px=area,
                             reason=f"bright blob of {area:.0f} px, expected about {expected:.0f} px")
        if mode == "tracking" and (x0 == 0 or y0 == 0 or x0 + w == patch.shape[1] or y0 + h == patch.shape[0]
                                   ) and (u1 - u0, v1 - v0) != image.shape[::-1]:
            return Detection(False, mode=mode, reason="sphere at the edge of the tracking window")
        # the blob's box and a rim of RIM pixels: all the rest of the window weighs nothing
        r0, r1 = max(y0 - RIM, 0), min(y0 + h + RIM, patch.shape[0])
        c0, c1 = max(x0 - RIM, 0), min(x0 + w + RIM, patch.shape[1])
        # the blob, its rim (RIM 4-neighbour steps) and the dimmest (edge-shaded) interior
        # level: the 10th percentile of the blob's values, as np.percentile(values, 10)
        blob, region, reference = _kernel("_blob_kernel")(patch[r0:r1, c0:c1], labels[r0:r1, c0:c1], best, RIM,
                                                          patch.dtype == np.uint8)
        # coverage weights over the blob and its rim (float32):
        # clip((box - background) / max(reference - background, 1), 0, 1) * region
        weights = _kernel("_weights_kernel")(patch[r0:r1, c0:c1], region, background,
                                             max(reference - background, 1.0))
        total = float(weights.sum())
        u = u0 + c0 + float(weights.sum(axis=0) @ np.arange(c1 - c0)) / total
        v = v0 + r0 + float(weights.sum(axis=1) @ np.arange(r1 - r0)) / total
        # the usual round blob is recognized by the kernel; any other the numpy version decides
        occluded = None if _kernel("_round_outline_kernel")(blob, OUTLINE_TOLERANCE_PX, OUTLINE_SHARE) == 1 \
            else _occlusion_fit(blob)
        if occluded is not None:  # part of the outline is not on the circle: fit the arc instead
            return Detection(True, u0 + c0 + occluded[0], v0 + r0 + occluded[1], total, mode,
                             "partly occluded: arc fit")
        return Detection(True, u, v, total, mode)


RIM = 2
"""Pixels around the blob that weigh their coverage (the anti-aliased edge)."""
_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=np.uint8)


def _erode(blob: np.ndarray) -> np.ndarray:
    """``blob`` shrunk by one 4-neighbour step (outside the array counts as empty)."""
    import cv2

    return cv2.erode(blob.view(np.uint8), _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def _fit_circle(points):
    """Least-squares circle (centre u, v and radius) through points (n, 2): the algebraic
    fit ``x^2 + y^2 = 2 a x + 2 b y + c``, solved about the points' mean, where its normal
    equations split into a 2 x 2 system and ``c`` (LinAlgError if they are singular)."""
    n = len(points)
    mean = points.sum(axis=0) / n  # points.mean(axis=0) without its call overhead: the same sum and division
    x, y = (points - mean).T
    z = x * x + y * y
    sxx, sxy, syy = float(x @ x), float(x @ y), float(y @ y)
    det = sxx * syy - sxy * sxy
    if not det > 1e-12 * max(sxx * syy, 1e-300):
        raise np.linalg.LinAlgError("the points lie on a line")
    zx, zy = float(z @ x) / 2, float(z @ y) / 2
    a, b = (syy * zx - sxy * zy) / det, (sxx * zy - sxy * zx) / det
    c = float(z.sum() / n)
    return a + mean[0], b + mean[1], math.sqrt(max(c + a * a + b * b, 0.0))


OUTLINE_TOLERANCE_PX = 1.0
"""Distance [px] of an outline pixel from the fitted circle within which it is on it."""
OUTLINE_SHARE = 0.85
"""Share of the outline pixels on the circle above which the outline is round (not occluded)."""


def _occlusion_fit(blob, tolerance_px: float = OUTLINE_TOLERANCE_PX, inlier_share: float = OUTLINE_SHARE,
                   seed: int = 0):
    """For a blob whose outline is partly not circular (an occluded sphere): the centre of
    the circle through its circular part (RANSAC on the outline pixels), else None."""
    import cv2

    # the outline: the blob less its erosion; its pixels (x, y) in raster order, as np.nonzero gives them
    outline = cv2.subtract(blob.view(np.uint8), _erode(blob).view(np.uint8))
    found = cv2.findNonZero(outline)
    if found is None or len(found) < 12:
        return None
    points = found.reshape(-1, 2).astype(float)
    cu, cv, r = _fit_circle(points)
    residual = np.abs(np.hypot(points[:, 0] - cu, points[:, 1] - cv) - r)
    if np.mean(residual <= tolerance_px) >= inlier_share:
        return None  # the whole outline is round: the weighted centroid is more precise
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(60):
        sample = points[rng.choice(len(points), 3, replace=False)]
        try:
            cu, cv, r = _fit_circle(sample)
        except np.linalg.LinAlgError:
            continue
        inliers = np.abs(np.hypot(points[:, 0] - cu, points[:, 1] - cv) - r) <= tolerance_px
        if best is None or inliers.sum() > best.sum():
            best = inliers
    if best is None or best.sum() < 0.4 * len(points):
        return None
    cu, cv, _ = _fit_circle(points[best])
    return cu, cv


def detect_sphere(image: np.ndarray, expected_radius_px: float = 12.0) -> Detection:
    """One full-frame detection (no tracking history)."""
    return SphereDetector(expected_radius_px).detect(image)


# ---- compiled kernels (numba) of the window's first steps and of the roundness test ----
# A tracking window is 81 x 81 pixels: numpy and OpenCV calls cost more than their work
# there. The kernels give the same values as the calls they replace (the median and maximum
# exactly, the components in OpenCV's order: tests/test_vision_speed_paths.py); compiled on
# first use and cached beside this file (numba's cache).

def _levels_kernel(patch, border):
    """The median of the window's border (as np.median) and the window's maximum;
    ``border`` is scratch of 2 (rows + cols) - 4 values."""
    rows, cols = patch.shape
    n = 0
    for j in range(cols):
        border[n], border[n + 1] = patch[0, j], patch[rows - 1, j]
        n += 2
    for i in range(1, rows - 1):
        border[n], border[n + 1] = patch[i, 0], patch[i, cols - 1]
        n += 2
    ordered = np.sort(border[:n])
    peak = patch[0, 0]
    for i in range(rows):
        for j in range(cols):
            if patch[i, j] > peak:
                peak = patch[i, j]
    return (float(ordered[(n - 1) // 2]) + float(ordered[n // 2])) / 2, float(peak)


def _scan_kernel(image, step, eight_bit):
    """The full search's scan of a frame, the scan lines being every ``step``-th row and
    column from ``step // 2``: their median (as np.median; of 8-bit values from their
    histogram, of others by sorting), their brightest pixel's value, row and column (the
    first in raster order, as np.argmax; in scan-line units), and the frame's maximum."""
    rows, cols = image.shape
    count = ((rows - step // 2 + step - 1) // step) * ((cols - step // 2 + step - 1) // step)
    histogram = np.zeros(256 if eight_bit else 0, dtype=np.int64)
    values = np.empty(0 if eight_bit else count, dtype=np.float64)
    n, brightest, best_row, best_col = 0, image[step // 2, step // 2], 0, 0
    for i, r in enumerate(range(step // 2, rows, step)):
        for j, c in enumerate(range(step // 2, cols, step)):
            value = image[r, c]
            if eight_bit:
                histogram[int(value)] += 1
            else:
                values[n] = value
            n += 1
            if value > brightest:
                brightest, best_row, best_col = value, i, j
    peak = image[0, 0]
    for r in range(rows):
        for c in range(cols):
            peak = max(peak, image[r, c])
    if eight_bit:  # the two middle order statistics from the cumulative histogram
        low = high = -1
        cumulative = 0
        for level in range(256):
            cumulative += histogram[level]
            if low < 0 and cumulative >= (n - 1) // 2 + 1:
                low = level
            if cumulative >= n // 2 + 1:
                high = level
                break
        median = (float(low) + float(high)) / 2
    else:
        ordered = np.sort(values)
        median = (float(ordered[(n - 1) // 2]) + float(ordered[n // 2])) / 2
    return median, float(brightest), best_row, best_col, float(peak)


def _blob_kernel(patch, labels, best, rim, eight_bit):
    """The blob (``labels == best``), the blob grown by ``rim`` 4-neighbour steps (a
    diamond; nothing outside the box) and the 10th percentile of the blob's values with
    linear interpolation, as ``np.percentile(values, 10)`` of the float32 values (of 8-bit
    values from their histogram, of others by sorting)."""
    rows, cols = patch.shape
    blob = np.zeros((rows, cols), dtype=np.bool_)
    region = np.zeros((rows, cols), dtype=np.bool_)
    histogram = np.zeros(256 if eight_bit else 0, dtype=np.int64)
    values = np.empty(0 if eight_bit else rows * cols, dtype=np.float32)
    n = 0
    for i in range(rows):
        for j in range(cols):
            if labels[i, j] == best:
                blob[i, j] = region[i, j] = True
                if eight_bit:
                    histogram[int(patch[i, j])] += 1
                else:
                    values[n] = np.float32(patch[i, j])
                n += 1
    # a pixel within rim steps of the blob is within rim steps of an outline pixel (the
    # nearest blob pixel has a neighbour outside the blob): grow the outline only
    for i in range(rows):
        for j in range(cols):
            if blob[i, j] and not (0 < i < rows - 1 and 0 < j < cols - 1 and blob[i - 1, j] and blob[i + 1, j]
                                   and blob[i, j - 1] and blob[i, j + 1]):
                for di in range(-rim, rim + 1):
                    reach = rim - abs(di)
                    for dj in range(-reach, reach + 1):
                        if 0 <= i + di < rows and 0 <= j + dj < cols:
                            region[i + di, j + dj] = True
    position = 0.1 * (n - 1)
    low = int(position)
    high = min(low + 1, n - 1)
    if eight_bit:  # the low-th and high-th smallest from the cumulative histogram
        a = b = -1.0
        cumulative = 0
        for level in range(256):
            cumulative += histogram[level]
            if a < 0 and cumulative > low:
                a = float(level)
            if cumulative > high:
                b = float(level)
                break
    else:
        ordered = np.sort(values[:n])
        a, b = float(ordered[low]), float(ordered[high])
    # part[low] + (position - low) * (part[high] - part[low]) with part[low] a float32, as numpy computes it
    reference = float(np.float32(a) + np.float32((position - low) * (b - a)))
    return blob, region, reference


def _weights_kernel(box, region, background, scale):
    """``clip((box - background) / scale, 0, 1) * region`` in float32 as numpy computes it
    from a float32 box (the Python floats taken as float32)."""
    rows, cols = box.shape
    weights = np.zeros((rows, cols), dtype=np.float32)
    offset, divisor = np.float32(background), np.float32(scale)
    for i in range(rows):
        for j in range(cols):
            if region[i, j]:
                weights[i, j] = min(max((np.float32(box[i, j]) - offset) / divisor, np.float32(0.0)), np.float32(1.0))
    return weights


def _components_kernel(patch, level, labels, queue):
    """The 4-connected components of ``patch > level`` into ``labels`` (0 background,
    1.. in the raster order of their first pixels, as OpenCV numbers them): their count,
    the largest's label (the first of the equally large), area and box (x, y, width,
    height); ``queue`` is scratch of a (row, column) pair per pixel."""
    rows, cols = patch.shape
    labels[:, :] = 0
    count, best, best_area = 0, 0, 0
    bx0 = by0 = bx1 = by1 = 0
    for i0 in range(rows):
        for j0 in range(cols):
            if labels[i0, j0] != 0 or not patch[i0, j0] > level:
                continue
            count += 1
            labels[i0, j0] = count
            queue[0, 0], queue[0, 1] = i0, j0
            head, tail = 0, 1
            x0, x1, y0, y1 = j0, j0, i0, i0
            while head < tail:
                i, j = queue[head, 0], queue[head, 1]
                head += 1
                x0, x1, y1 = min(x0, j), max(x1, j), max(y1, i)
                for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    ni, nj = i + di, j + dj
                    if 0 <= ni < rows and 0 <= nj < cols and labels[ni, nj] == 0 and patch[ni, nj] > level:
                        labels[ni, nj] = count
                        queue[tail, 0], queue[tail, 1] = ni, nj
                        tail += 1
            if tail > best_area:
                best, best_area, bx0, by0, bx1, by1 = count, tail, x0, y0, x1, y1
    return count, best, best_area, bx0, by0, bx1 - bx0 + 1, by1 - by0 + 1


def _round_outline_kernel(blob, tolerance, share):
    """Whether the blob's outline is round as :func:`_occlusion_fit` decides it (at least
    ``share`` of its pixels within ``tolerance`` of their fitted circle): 1 round, 0 not,
    -1 too close to call at rounding level (a residual within 1e-6 px of the tolerance, or
    a poorly conditioned fit), for the numpy version to decide."""
    rows, cols = blob.shape
    n, sx, sy = 0, 0.0, 0.0
    for i in range(rows):
        for j in range(cols):
            if blob[i, j] and not (0 < i < rows - 1 and 0 < j < cols - 1 and blob[i - 1, j] and blob[i + 1, j]
                                   and blob[i, j - 1] and blob[i, j + 1]):
                n += 1
                sx += j
                sy += i
    if n < 12:
        return 1  # too few outline pixels to judge: the weighted centroid
    mx, my = sx / n, sy / n
    sxx = sxy = syy = zx = zy = sz = 0.0
    for i in range(rows):
        for j in range(cols):
            if blob[i, j] and not (0 < i < rows - 1 and 0 < j < cols - 1 and blob[i - 1, j] and blob[i + 1, j]
                                   and blob[i, j - 1] and blob[i, j + 1]):
                x, y = j - mx, i - my
                z = x * x + y * y
                sxx += x * x
                sxy += x * y
                syy += y * y
                zx += z * x
                zy += z * y
                sz += z
    det = sxx * syy - sxy * sxy
    if not det > 1e-6 * sxx * syy:
        return -1
    zx, zy = zx / 2, zy / 2
    a, b = (syy * zx - sxy * zy) / det, (sxx * zy - sxy * zx) / det
    cu, cv = a + mx, b + my
    r = math.sqrt(max(sz / n + a * a + b * b, 0.0))
    inliers, closest = 0, np.inf
    for i in range(rows):
        for j in range(cols):
            if blob[i, j] and not (0 < i < rows - 1 and 0 < j < cols - 1 and blob[i - 1, j] and blob[i + 1, j]
                                   and blob[i, j - 1] and blob[i, j + 1]):
                residual = abs(math.hypot(j - cu, i - cv) - r)
                closest = min(closest, abs(residual - tolerance))
                if residual <= tolerance:
                    inliers += 1
    if closest < 1e-6:
        return -1
    return 1 if inliers / n >= share else 0


_KERNELS: dict = {}
_WARM: list = []


def _warm_up() -> None:
    """Run every kernel of an 8-bit frame once per process (a full search and tracking on
    a small synthetic frame), so that numba loads or compiles them now."""
    if _WARM:
        return
    _WARM.append(True)
    v, u = np.mgrid[0:96, 0:128]
    frame = np.where((u - 60.3) ** 2 + (v - 47.6) ** 2 <= 100, 200, 20).astype(np.uint8)
    frame[40:50, 64:80] = 20  # partly hidden: the arc fit's path too
    detector = SphereDetector(expected_radius_px=10.0)
    detector.detect(frame)
    detector.detect(frame)


def _kernel(name: str):
    """The compiled kernel ``name`` (numba, imported on first use: ``import numba`` costs
    about 0.5 s, which a process that detects nothing should not pay)."""
    kernel = _KERNELS.get(name)
    if kernel is None:
        import numba

        # error_model="numpy": a division by zero gives inf or nan, as numpy's, not an exception.
        # numba's cache is keyed on this file's stamp, not on the module's name it stores (the
        # kernels were cosim.vision.* before they were ip3d.cosim.vision.*): a rename needs an edit here
        kernel = _KERNELS[name] = numba.njit(cache=True, error_model="numpy")(globals()[name])
    return kernel
