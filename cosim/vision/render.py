"""Synthetic camera frames: the white sphere (optionally the rod and the cart), the
calibration sheet of 7 x 7 white circles. 8-bit greyscale, anti-aliased by supersampling.

Figures not in the paper are [assumptions] given as defaults: sphere radius 2 cm, circle
radius 6 mm, grey levels (background 20, sphere 235, sheet 8, circles 240, table 90).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ip3d.cosim.vision.camera import Camera

__all__ = ["Scene", "render_sphere_frame", "render_calibration_sheet", "SUPERSAMPLING"]

SUPERSAMPLING = 4  # samples per pixel and axis


@dataclass
class Scene:
    """Grey levels and sizes of the rendered scene [assumptions]."""

    sphere_radius: float = 0.02  # [m]
    background: float = 20.0
    sphere: float = 235.0
    rod: float = 70.0
    rod_radius: float = 0.004  # [m]
    cart: float = 45.0
    cart_half_size: float = 0.06  # [m]
    rod_length: float = 0.5  # [m], the joint is this far below the upright sphere
    light_gradient: float = 0.0  # relative change of the lighting across the image width
    glare: float = 0.0  # grey levels added by a specular spot on the sphere


def _subpixel_grid(u0, u1, v0, v1):
    s = SUPERSAMPLING
    offsets = (np.arange(s) + 0.5) / s - 0.5
    us = (np.arange(u0, u1)[:, None] + offsets[None, :]).ravel()
    vs = (np.arange(v0, v1)[:, None] + offsets[None, :]).ravel()
    return np.meshgrid(us, vs)


def _downsample(samples, rows, cols):
    s = SUPERSAMPLING
    return samples.reshape(rows, s, cols, s).mean(axis=(1, 3))


def _sphere_coverage(camera: Camera, centre, radius, u0, u1, v0, v1, glint: bool = True):
    """Fraction of each pixel of the window covered by the sphere, its mean shading cosine
    and its mean glint (``cos**40``; None unless ``glint``), each (rows, cols).

    Exact where it matters: the pixels that the silhouette crosses (an edge band a little
    wider than a pixel) are supersampled ``SUPERSAMPLING`` x ``SUPERSAMPLING`` with a ray
    cast to the exact sphere per sample, so the silhouette is the true perspective one.
    The pixels inside the band are covered whole and shaded from their centre ray; the
    ones outside are not covered.
    """
    oc = centre - camera.position
    distance2 = float(oc @ oc)
    # a pixel's corners are 0.71 px from its centre, at most 0.71 / f rad (off axis
    # less), so its rays' miss distances lie within 0.71 |oc| / f of its centre ray's: a
    # band of 1 px is safe (with distortion, which can widen a pixel's rays: 2.5 px)
    band = (2.5 if camera.k1 else 1.0) * math.sqrt(distance2) / camera.focal_px
    rays = _Rays(camera, oc)
    if not camera.k1 and SUPERSAMPLING == 4:  # the compiled kernel (16 rays a pixel): the expressions below
        shape = (v1 - v0, u1 - u0)
        coverage, lit = np.empty(shape), np.empty(shape)
        shine = np.empty(shape if glint else (0, 0))
        _kernel("_coverage_kernel")(u0, v0, coverage, lit, shine, rays.basis,
                                    rays.oa, rays.ob, rays.occ, distance2, float(radius), float(radius) ** 2, band,
                                    float(camera.position[2]), float(centre[2]), _SAMPLES_U, _SAMPLES_V)
        return coverage, lit, (shine if glint else None)
    along, dz = rays.along(np.arange(u0, u1, dtype=float)[None, :], np.arange(v0, v1, dtype=float)[:, None])
    excess = distance2 - along ** 2  # squared distance of the centre from each pixel's centre ray
    miss = np.sqrt(np.maximum(excess, 0.0))
    inside = miss <= radius - band
    up = _up(camera, along, dz, excess, centre, radius)
    coverage = inside.astype(float)
    lit = np.where(inside, up, 0.0)
    shine = np.where(inside, up ** 40, 0.0) if glint else None
    rows, cols = np.nonzero(np.abs(miss - radius) < band)
    if len(rows):
        n = SUPERSAMPLING ** 2
        su = ((cols + u0).astype(float)[:, None] + _SAMPLES_U[None, :]).ravel()  # the edge pixels' samples, flat
        sv = ((rows + v0).astype(float)[:, None] + _SAMPLES_V[None, :]).ravel()
        along_s, dz_s = rays.along(su, sv)
        excess_s = distance2 - along_s ** 2
        hit = excess_s <= radius ** 2
        up_s = np.where(hit, _up(camera, along_s, dz_s, excess_s, centre, radius), 0.0)
        coverage[rows, cols] = hit.reshape(-1, n).sum(axis=1) / n
        lit[rows, cols] = up_s.reshape(-1, n).sum(axis=1) / n
        if glint:
            shine[rows, cols] = (up_s ** 40).reshape(-1, n).sum(axis=1) / n
    return coverage, lit, shine


_OFFSETS = (np.arange(SUPERSAMPLING) + 0.5) / SUPERSAMPLING - 0.5
_SAMPLES_U = np.tile(_OFFSETS, SUPERSAMPLING)  # the sample points of a pixel, row by row
_SAMPLES_V = np.repeat(_OFFSETS, SUPERSAMPLING)


class _Rays:
    """Rays of a camera as seen against one sphere centre ``oc`` (from the camera, [m]).

    Without distortion the unnormalized ray through pixel (u, v) is linear in (u, v),
    ``w = u a + v b + c`` (the rows of ``K^-T R``), so the distance along it to the point
    nearest the centre and its vertical component are linear forms over the root of a
    quadratic one: no (..., 3) arrays. With distortion, :meth:`Camera.rays`.
    """

    def __init__(self, camera: Camera, oc):
        self.camera, self.oc = camera, oc
        if not camera.k1:
            self.basis = _ray_basis(camera)
            self.a, self.b, self.c = self.basis
            self.oa, self.ob, self.occ = float(self.a @ oc), float(self.b @ oc), float(self.c @ oc)

    def along(self, u, v):
        """``d . oc`` [m] and ``d_z`` of the unit rays ``d`` through (u, v) (broadcast)."""
        if self.camera.k1:
            d = self.camera.rays(*np.broadcast_arrays(u, v))
            return d @ self.oc, d[..., 2]
        wz, norm = _ray_norm(self.a, self.b, self.c, u, v)
        return (u * self.oa + v * self.ob + self.occ) / norm, wz / norm


def _ray_norm(a, b, c, u, v):
    """``w_z`` and ``|w|`` of the rays ``w = u a + v b + c`` (broadcast)."""
    wz = u * a[2] + v * b[2] + c[2]
    return wz, np.sqrt((u * a[0] + v * b[0] + c[0]) ** 2 + (u * a[1] + v * b[1] + c[1]) ** 2 + wz * wz)


_RAY_BASES: dict = {}


def _ray_basis(camera: Camera) -> np.ndarray:
    """The rows a, b, c of ``K^-T R`` (3, 3), computed once per camera set-up."""
    key = (camera.focal_px, camera.cx, camera.cy, camera.R.tobytes())
    basis = _RAY_BASES.get(key)
    if basis is None:
        if len(_RAY_BASES) >= 16:  # a few cameras at a time: bound the memory
            _RAY_BASES.clear()
        basis = _RAY_BASES[key] = np.linalg.inv(camera.K).T @ camera.R
    return basis


def _up(camera, along, dz, excess, centre, radius):
    """The vertical component of the sphere's surface normal where the rays first hit it
    (clipped to [0, 1]; meaningless for a ray that misses); ``excess`` is
    ``|oc|^2 - along^2``, the squared distance of the centre from the ray."""
    # np.maximum / np.minimum: np.clip's values at a fraction of its call overhead
    depth = along - np.sqrt(np.maximum(radius ** 2 - excess, 0.0))
    return np.minimum(np.maximum((camera.position[2] + dz * depth - centre[2]) / radius, 0.0), 1.0)


_NO_NOISE = np.zeros((0, 0), dtype=np.float32)
"""The noise field of a noise-free frame (for the compiled kernel)."""
_NOISE_SPARE = 64
"""Rows a bank field is longer than the frame: the room of the frame's random offset."""
_NOISE_BANKS: dict = {}
_BACKGROUNDS: dict = {}


def _noise_bank(height: int, width: int) -> np.ndarray:
    """16 fields of unit Gaussian noise (float32), flat, ``_NOISE_SPARE`` rows longer than a frame."""
    shape = (16, (height + _NOISE_SPARE) * width)
    bank = _NOISE_BANKS.get((height, width))
    if bank is None:
        bank = np.random.default_rng(12345).standard_normal(shape, dtype=np.float32)
        _NOISE_BANKS.clear()  # one frame size at a time: bound the memory
        _BACKGROUNDS.clear()
        _NOISE_BANKS[(height, width)] = bank
    return bank


def _background(camera: Camera, scene: Scene, rng):
    """The empty frame (a new uint8 array) and the unit noise field it was made with
    (a float32 view, None without noise).

    Drawing 480 000 normal numbers per frame would dominate a simulation, so the field is
    a stretch of one of a bank of 16 independent fields, picked at random and starting at
    a random one of its first ``_NOISE_SPARE`` x width pixels each frame (819 200
    different fields at 800 x 600): white and Gaussian within a frame, uncorrelated
    between successive frames for a detector that looks at a few hundred pixels. The
    background levels of each field are quantized once (a bank of empty frames), so a
    frame costs one contiguous copy. The same field serves the background and the sphere,
    so a sphere moved a little sees the same noise (results change continuously with the
    plant's motion).
    """
    shape = (camera.height, camera.width)
    if rng is None or not camera.noise_std:
        return np.full(shape, np.uint8(np.clip(round(scene.background), 0, 255))), None
    bank = _noise_bank(*shape)
    key = (shape, float(scene.background), float(camera.noise_std))
    levels = _BACKGROUNDS.get(key)
    if levels is None:
        if len(_BACKGROUNDS) >= 4:  # a few scenes at a time: bound the memory
            _BACKGROUNDS.clear()
        levels = _BACKGROUNDS[key] = np.clip(np.rint(scene.background + camera.noise_std * bank), 0, 255
                                             ).astype(np.uint8)
    k, start = int(rng.integers(16)), int(rng.integers(_NOISE_SPARE * shape[1]))  # as integers(0, (16, n)) draws them
    stretch = slice(start, start + shape[0] * shape[1])
    return levels[k, stretch].reshape(shape).copy(), bank[k, stretch].reshape(shape)


def render_sphere_frame(camera: Camera, sphere_centres, scene: Scene | None = None, cart=None, rng=None,
                        occluder=None) -> np.ndarray:
    """A frame of the sphere (uint8, height x width).

    Parameters
    ----------
    camera : Camera
    sphere_centres : array_like, shape (3,) or (n, 3)
        Sphere centre in the world frame [m]; several positions are averaged (motion blur
        over the exposure).
    scene : Scene, optional
    cart : array_like, shape (2,), optional
        Cart position (x, y) [m]: draws the cart and the rod (from the joint to the sphere).
    rng : numpy.random.Generator, optional
        Adds the camera's sensor noise when given.
    occluder : tuple (u0, v0, u1, v1), optional
        A dark rectangle [px] drawn over the sphere (a partly occluded sphere).
    """
    scene = scene or Scene()
    image, noise = _background(camera, scene, rng)
    centres = np.atleast_2d(np.asarray(sphere_centres, dtype=float))
    if cart is not None:
        _draw_cart_and_rod(image, camera, centres[0], np.asarray(cart, dtype=float), scene)
    boxes = [b for b in (_sphere_box(camera, c, scene.sphere_radius) for c in centres) if b is not None]
    if boxes:
        u0, v0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
        u1, v1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
        if len(centres) == 1:  # the sum below with one term, without its exact no-ops (+ 0, / 1, + 0 x glint)
            coverage, lit, glint = _sphere_coverage(camera, centres[0], scene.sphere_radius, u0, u1, v0, v1,
                                                    glint=bool(scene.glare))
            # where nothing is covered nothing is lit either: lit / 1e-9 = 0 there
            layer = scene.sphere * (0.85 + 0.15 * (lit / np.maximum(coverage, 1e-9))) * coverage
            if glint is not None:
                layer += scene.glare * glint
            covered = coverage
        else:
            layer, covered = 0.0, 0.0
            for centre in centres:
                coverage, lit, glint = _sphere_coverage(camera, centre, scene.sphere_radius, u0, u1, v0, v1)
                shade = scene.sphere * (0.85 + 0.15 * (lit / np.maximum(coverage, 1e-9)))
                layer = layer + (shade * coverage + scene.glare * glint) / len(centres)
                covered = covered + coverage / len(centres)
        # window (float32) * (1 - covered) + layer, and the sphere's pixels get the same noise
        # field as the background: + covered * noise_std * noise, rounded
        _kernel("_composite_kernel")(image, u0, v0, covered, layer, _NO_NOISE if noise is None else noise,
                                     float(camera.noise_std))
    if scene.light_gradient:
        gain = 1 + scene.light_gradient * (np.arange(camera.width)[None, :] / camera.width - 0.5)
        image = np.clip(np.rint(image * gain), 0, 255).astype(np.uint8)
    if occluder is not None:
        u0, v0, u1, v1 = occluder
        image[v0:v1, u0:u1] = np.uint8(scene.background)
    return image


def _sphere_box(camera, centre, radius, margin=2):
    """Pixel window [u0, u1) x [v0, v1) holding the sphere's image, or None if outside.

    The window is the projection of a box around the sphere (1.05 times its radius) and
    ``margin`` pixels, so it holds the silhouette and its edge band with room to spare:
    the pixels it adds or drops at a rounding-level change are not covered, and a frame
    does not depend on how exactly it is computed."""
    if camera.k1:
        if camera.to_camera(centre)[2] <= radius:
            return None
        uv = camera.project(centre + _BOX_CORNERS * (radius * 1.05))
        u0, v0 = max(math.floor(uv[:, 0].min()) - margin, 0), max(math.floor(uv[:, 1].min()) - margin, 0)
        u1 = min(math.ceil(uv[:, 0].max()) + margin + 1, camera.width)
        v1 = min(math.ceil(uv[:, 1].max()) + margin + 1, camera.height)
    else:
        u0, u1, v0, v1 = _kernel("_box_kernel")(centre, camera.position, camera.R, float(camera.focal_px),
                                                float(camera.cx), float(camera.cy), float(radius), margin,
                                                camera.width, camera.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


_BOX_CORNERS = np.array([[dx, dy, dz] for dx in (-1, 1) for dy in (-1, 1) for dz in (-1, 1)], dtype=float)


def _draw_cart_and_rod(image, camera, sphere, cart, scene):
    """Draw the cart, a square at the joint's height, and the rod, a thick line from the
    joint to the sphere: the pixels whose centres lie in the cart's projected square (or
    on its edges), then those within half the rod's width of its projected axis."""
    h, z = scene.cart_half_size, -scene.rod_length
    x, y = float(cart[0]), float(cart[1])
    points = np.array([[x - h, y - h, z], [x + h, y - h, z], [x + h, y + h, z], [x - h, y + h, z], [x, y, z],
                       sphere])
    width = max(1.0, camera.focal_px * scene.rod_radius / camera.to_camera(sphere)[2])
    # the projection of the six points: Camera.project's, the last step (x / z) in the kernel
    placed = camera.project(points) if camera.k1 else (points - camera.position) @ camera.R.T
    _kernel("_cart_and_rod_kernel")(image, placed, bool(camera.k1), float(camera.focal_px), float(camera.cx),
                                    float(camera.cy), float(width), np.uint8(scene.cart), np.uint8(scene.rod))


def render_calibration_sheet(camera: Camera, pitch: float = 0.025, circle_radius: float = 0.006,
                             rows: int = 7, sheet_level: float = 8.0, circle_level: float = 240.0,
                             table_level: float = 90.0, margin: float = 0.02, rng=None) -> np.ndarray:
    """The calibration sheet at the sphere plane (z = 0), its centre circle at the origin."""
    image = np.empty((camera.height, camera.width), dtype=np.float32)
    half = (rows - 1) / 2 * pitch + circle_radius + margin
    band = 100  # rows at a time, to bound memory
    for v0 in range(0, camera.height, band):
        v1 = min(v0 + band, camera.height)
        U, V = _subpixel_grid(0, camera.width, v0, v1)
        d = camera.rays(U, V)
        scale = -camera.position[2] / d[..., 2]  # ray to the plane z = 0
        x = camera.position[0] + scale * d[..., 0]
        y = camera.position[1] + scale * d[..., 1]
        k = (rows - 1) / 2
        ix = np.clip(np.rint(x / pitch), -k, k)
        iy = np.clip(np.rint(y / pitch), -k, k)
        in_circle = (x - ix * pitch) ** 2 + (y - iy * pitch) ** 2 <= circle_radius ** 2
        on_sheet = (np.abs(x) <= half) & (np.abs(y) <= half) & (scale > 0)
        level = np.where(on_sheet, np.where(in_circle, circle_level, sheet_level), table_level)
        image[v0:v1] = _downsample(level, v1 - v0, camera.width)
    if rng is not None and camera.noise_std:
        image += rng.standard_normal(image.shape, dtype=np.float32) * camera.noise_std
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


# ---- compiled kernels (numba): the numpy expressions above, pixel by pixel, in the same order ----
# A frame's few thousand array elements cost numpy a call per operation (a few microseconds
# each); the kernels run the same IEEE operations in one pass, so the pixels are the same
# (tests/test_vision_speed_paths.py holds frames of the numpy renderer they replaced). Each
# is compiled on first use and cached beside this file (numba's cache).

def _box_kernel(centre, position, R, focal, cx, cy, radius, margin, width, height):
    """:func:`_sphere_box` of an undistorted camera: the bounds of the projected corners of
    the box around the sphere; an empty window (0, 0, 0, 0) when the sphere is not in
    front of the camera."""
    depth = 0.0
    for k in range(3):
        depth += R[2, k] * (centre[k] - position[k])
    if depth <= radius:
        return 0, 0, 0, 0
    u_low = v_low = np.inf
    u_high = v_high = -np.inf
    half = radius * 1.05
    for corner in range(8):
        point = (centre[0] + (half if corner & 4 else -half) - position[0],
                 centre[1] + (half if corner & 2 else -half) - position[1],
                 centre[2] + (half if corner & 1 else -half) - position[2])
        x = R[0, 0] * point[0] + R[0, 1] * point[1] + R[0, 2] * point[2]
        y = R[1, 0] * point[0] + R[1, 1] * point[1] + R[1, 2] * point[2]
        z = R[2, 0] * point[0] + R[2, 1] * point[1] + R[2, 2] * point[2]
        if not z > 0:  # the sphere reaches the camera's plane: the whole frame holds it
            return 0, width, 0, height
        u, v = focal * (x / z) + cx, focal * (y / z) + cy
        u_low, u_high = min(u_low, u), max(u_high, u)
        v_low, v_high = min(v_low, v), max(v_high, v)
    return (max(math.floor(u_low) - margin, 0), min(math.ceil(u_high) + margin + 1, width),
            max(math.floor(v_low) - margin, 0), min(math.ceil(v_high) + margin + 1, height))


def _coverage_kernel(u0, v0, coverage, lit, shine, basis, oa, ob, occ, distance2, radius, radius2, band, height,
                     centre_z, samples_u, samples_v):
    """:func:`_sphere_coverage` of an undistorted camera into ``coverage``, ``lit`` and
    ``shine`` (rows, cols; ``shine`` with no rows: no glint)."""
    rows, cols = coverage.shape
    inner = radius - band
    glint = shine.shape[0] > 0
    # the 16 samples' sums in the order of numpy's sum over a row of 16: eight partial sums
    # (sample k and k + 8), then pairs of pairs; the same rounding
    lit8 = np.empty(8)
    shine8 = np.empty(8)
    for i in range(rows):
        v = float(v0 + i)
        for j in range(cols):
            u = float(u0 + j)
            # the pixel centre's ray, as _ray_norm computes it (in the kernel rather than from a
            # table: a table's window would be a cache miss per row in every frame)
            wz = u * basis[0, 2] + v * basis[1, 2] + basis[2, 2]
            wx = u * basis[0, 0] + v * basis[1, 0] + basis[2, 0]
            wy = u * basis[0, 1] + v * basis[1, 1] + basis[2, 1]
            n = math.sqrt(wx * wx + wy * wy + wz * wz)
            along = (u * oa + v * ob + occ) / n
            excess = distance2 - along * along
            miss = math.sqrt(max(excess, 0.0))
            if miss <= inner:
                depth = along - math.sqrt(max(radius2 - excess, 0.0))
                up = min(max((height + (wz / n) * depth - centre_z) / radius, 0.0), 1.0)
                coverage[i, j], lit[i, j] = 1.0, up
                if glint:
                    shine[i, j] = up ** 40.0
            elif abs(miss - radius) < band:  # the edge band: 16 rays per pixel
                hits = 0
                for k in range(16):
                    su, sv = u + samples_u[k], v + samples_v[k]
                    wz = su * basis[0, 2] + sv * basis[1, 2] + basis[2, 2]
                    wx = su * basis[0, 0] + sv * basis[1, 0] + basis[2, 0]
                    wy = su * basis[0, 1] + sv * basis[1, 1] + basis[2, 1]
                    n = math.sqrt(wx * wx + wy * wy + wz * wz)
                    along_s = (su * oa + sv * ob + occ) / n
                    excess_s = distance2 - along_s * along_s
                    up_s = 0.0
                    if excess_s <= radius2:
                        hits += 1
                        depth = along_s - math.sqrt(max(radius2 - excess_s, 0.0))
                        up_s = min(max((height + (wz / n) * depth - centre_z) / radius, 0.0), 1.0)
                    shine_s = up_s ** 40.0 if glint else 0.0
                    if k < 8:
                        lit8[k], shine8[k] = up_s, shine_s
                    else:
                        lit8[k - 8] += up_s
                        shine8[k - 8] += shine_s
                coverage[i, j] = hits / 16
                lit[i, j] = ((lit8[0] + lit8[1]) + (lit8[2] + lit8[3])
                             + ((lit8[4] + lit8[5]) + (lit8[6] + lit8[7]))) / 16
                if glint:
                    shine[i, j] = ((shine8[0] + shine8[1]) + (shine8[2] + shine8[3])
                                   + ((shine8[4] + shine8[5]) + (shine8[6] + shine8[7]))) / 16
            else:
                coverage[i, j], lit[i, j] = 0.0, 0.0
                if glint:
                    shine[i, j] = 0.0


def _composite_kernel(image, u0, v0, covered, layer, noise, noise_std):
    """``window * (1 - covered) + layer (+ covered * noise_std * noise)``, rounded into
    ``image`` (the window at u0, v0; ``noise`` with no rows: none)."""
    rows, cols = covered.shape
    noisy = noise.shape[0] > 0
    for i in range(rows):
        for j in range(cols):
            c = covered[i, j]
            x = np.float64(np.float32(image[v0 + i, u0 + j])) * (1 - c) + layer[i, j]
            if noisy:
                x += c * noise_std * np.float64(noise[v0 + i, u0 + j])
            image[v0 + i, u0 + j] = np.uint8(min(max(np.rint(x), 0.0), 255.0))


def _cart_and_rod_kernel(image, placed, projected, focal, cx, cy, width, cart_level, rod_level):
    """:func:`_draw_cart_and_rod`'s pixels. ``placed`` (6, 2 or 3): the cart's four corners,
    the joint and the sphere, in image coordinates (``projected``) or in camera coordinates
    (then projected here as :meth:`Camera.project` does); nothing is drawn if a point is
    at the camera's plane or behind it."""
    height, image_width = image.shape
    uv = np.empty((6, 2))
    for k in range(6):
        if projected:
            uv[k, 0], uv[k, 1] = placed[k, 0], placed[k, 1]
        else:
            uv[k, 0] = focal * (placed[k, 0] / placed[k, 2]) + cx
            uv[k, 1] = focal * (placed[k, 1] / placed[k, 2]) + cy
        if not (np.isfinite(uv[k, 0]) and np.isfinite(uv[k, 1])):
            return
    # the cart: the pixel centres on the inner side of every edge (a, b),
    # orientation ((bx - ax) (v - ay) - (by - ay) (u - ax)) >= 0, i.e. e u <= c, row by row
    u0 = max(math.floor(uv[:4, 0].min()), 0)
    v0 = max(math.floor(uv[:4, 1].min()), 0)
    u1 = min(math.ceil(uv[:4, 0].max()) + 1, image_width)
    v1 = min(math.ceil(uv[:4, 1].max()) + 1, height)
    twice_area = 0.0
    for k in range(4):
        twice_area += uv[k, 0] * uv[(k + 1) % 4, 1] - uv[(k + 1) % 4, 0] * uv[k, 1]
    if twice_area != 0:  # a degenerate polygon covers no pixel centre
        orientation = 1.0 if twice_area > 0 else -1.0
        for v_index in range(v0, v1):
            v = float(v_index)
            low, high = -np.inf, np.inf
            for k in range(4):
                ax, ay, bx, by = uv[k, 0], uv[k, 1], uv[(k + 1) % 4, 0], uv[(k + 1) % 4, 1]
                e = orientation * (by - ay)
                c = orientation * ((bx - ax) * (v - ay) + (by - ay) * ax)
                if e < 0:
                    low = max(low, c / e)
                elif e > 0:
                    high = min(high, c / e)
                elif c < 0:
                    high = -np.inf  # parallel to the row and outside it: the row is empty
            for u_index in range(u0, u1):
                u = float(u_index)
                if u >= low and u <= high:
                    image[v_index, u_index] = cart_level
    # the rod: in the segment's box grown by the width, the pixel centres whose nearest
    # point of the segment (parameter t in [0, 1]) is within half the width
    au, av, bu, bv = uv[4, 0], uv[4, 1], uv[5, 0], uv[5, 1]
    u0, v0 = max(math.floor(min(au, bu) - width), 0), max(math.floor(min(av, bv) - width), 0)
    u1 = min(math.ceil(max(au, bu) + width) + 1, image_width)
    v1 = min(math.ceil(max(av, bv) + width) + 1, height)
    du_ab, dv_ab = bu - au, bv - av
    length2 = max(du_ab * du_ab + dv_ab * dv_ab, 1e-12)
    half_width2 = (width / 2) ** 2
    for v_index in range(v0, v1):
        dv = float(v_index) - av
        for u_index in range(u0, u1):
            du = float(u_index) - au
            t = min(max((du * du_ab + dv * dv_ab) / length2, 0.0), 1.0)
            if (du - t * du_ab) ** 2 + (dv - t * dv_ab) ** 2 <= half_width2:
                image[v_index, u_index] = rod_level


_KERNELS: dict = {}


def _kernel(name: str):
    """The compiled kernel ``name`` (numba, imported on first use: ``import numba`` costs
    about 0.5 s, which a process that renders no frame should not pay)."""
    kernel = _KERNELS.get(name)
    if kernel is None:
        import numba

        # error_model="numpy": a division by zero gives inf or nan, as numpy's, not an exception.
        # numba's cache is keyed on this file's stamp, not on the module's name it stores (the
        # kernels were cosim.vision.* before they were ip3d.cosim.vision.*): a rename needs an edit here
        kernel = _KERNELS[name] = numba.njit(cache=True, error_model="numpy")(globals()[name])
    return kernel
