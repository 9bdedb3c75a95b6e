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

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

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
        median, peak = float(np.median(coarse)), float(image.max())
        if peak - median < 40:
            return Detection(False, mode="full", reason=f"no bright object (max {peak:.0f}, background {median:.0f})")
        threshold = self.threshold if self.threshold is not None else median + 0.5 * (peak - median)
        rows, cols = np.nonzero(coarse > threshold)
        if len(rows) == 0:
            return Detection(False, mode="full", reason="no pixel above the threshold on the scan lines")
        # the candidate: the scan-line hit nearest to the brightest hit's cluster
        values = coarse[rows, cols]
        k = int(np.argmax(values))
        centre = (cols[k] * s + s // 2, rows[k] * s + s // 2)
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
        patch = image[v0:v1, u0:u1].astype(np.float32)
        border = np.concatenate([patch[0], patch[-1], patch[1:-1, 0], patch[1:-1, -1]])
        background = float(np.median(border))
        peak = float(patch.max())
        if peak - background < 40:
            return Detection(False, mode=mode, reason=f"no bright object in the window (max {peak:.0f}, "
                                                      f"background {background:.0f})")
        level = threshold if threshold is not None else background + 0.5 * (peak - background)
        labels, count = ndimage.label(patch > level)
        if count == 0:
            return Detection(False, mode=mode, reason="nothing above the threshold")
        areas = ndimage.sum_labels(np.ones_like(patch), labels, index=np.arange(1, count + 1))
        best = int(np.argmax(areas)) + 1
        area = float(areas[best - 1])
        expected = np.pi * self.radius ** 2
        if area < 0.15 * expected or area > 6.0 * expected:
            return Detection(False, mode=mode, area_px=area,
                             reason=f"bright blob of {area:.0f} px, expected about {expected:.0f} px")
        blob = labels == best
        ys, xs = np.nonzero(blob)
        if mode == "tracking" and (xs.min() == 0 or ys.min() == 0 or xs.max() == patch.shape[1] - 1
                                   or ys.max() == patch.shape[0] - 1) and (u1 - u0, v1 - v0) != image.shape[::-1]:
            return Detection(False, mode=mode, reason="sphere at the edge of the tracking window")
        # coverage weights over the blob and a two-pixel rim
        region = ndimage.binary_dilation(blob, iterations=2)
        reference = float(np.percentile(patch[blob], 10))  # the dimmest (edge-shaded) interior level
        weights = np.clip((patch - background) / max(reference - background, 1.0), 0.0, 1.0) * region
        total = float(weights.sum())
        vv, uu = np.indices(patch.shape)
        u = u0 + float((weights * uu).sum()) / total
        v = v0 + float((weights * vv).sum()) / total
        occluded = _occlusion_fit(blob)
        if occluded is not None:  # part of the outline is not on the circle: fit the arc instead
            return Detection(True, u0 + occluded[0], v0 + occluded[1], total, mode, "partly occluded: arc fit")
        return Detection(True, u, v, total, mode)


def _fit_circle(points):
    """Least-squares circle (centre u, v and radius) through points (n, 2)."""
    A = np.column_stack([2 * points, np.ones(len(points))])
    b = (points ** 2).sum(axis=1)
    (cu, cv, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return cu, cv, float(np.sqrt(max(c + cu * cu + cv * cv, 0.0)))


def _occlusion_fit(blob, tolerance_px: float = 1.0, inlier_share: float = 0.85, seed: int = 0):
    """For a blob whose outline is partly not circular (an occluded sphere): the centre of
    the circle through its circular part (RANSAC on the outline pixels), else None."""
    outline = blob & ~ndimage.binary_erosion(blob)
    ys, xs = np.nonzero(outline)
    points = np.column_stack([xs, ys]).astype(float)
    if len(points) < 12:
        return None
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
