"""Synthetic camera frames: the white sphere (optionally the rod and the cart), the
calibration sheet of 7 x 7 white circles. 8-bit greyscale, anti-aliased by supersampling.

Figures not in the paper are [assumptions] given as defaults: sphere radius 2 cm, circle
radius 6 mm, grey levels (background 20, sphere 235, sheet 8, circles 240, table 90).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import Camera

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


def _sphere_coverage(camera: Camera, centre, radius, u0, u1, v0, v1):
    """Fraction of each pixel of the window covered by the sphere, its mean shading cosine
    and its mean glint (``cos**40``), each (rows, cols).

    Exact where it matters: the pixels that the silhouette crosses (an edge band a little
    wider than a pixel) are supersampled ``SUPERSAMPLING`` x ``SUPERSAMPLING`` with a ray
    cast to the exact sphere per sample, so the silhouette is the true perspective one.
    The pixels inside the band are covered whole and shaded from their centre ray; the
    ones outside are not covered.
    """
    centre = np.asarray(centre, dtype=float)
    oc = centre - camera.position
    distance2 = float(oc @ oc)
    # a pixel's corners are 0.71 px from its centre, at most 0.71 / f rad (off axis
    # less), so its rays' miss distances lie within 0.71 |oc| / f of its centre ray's: a
    # band of 1 px is safe (with distortion, which can widen a pixel's rays: 2.5 px)
    band = (2.5 if camera.k1 else 1.0) * math.sqrt(distance2) / camera.focal_px
    rays = _Rays(camera, oc)
    us = np.arange(u0, u1, dtype=float)
    vs = np.arange(v0, v1, dtype=float)
    along, dz = rays.along(us[None, :], vs[:, None])
    miss = np.sqrt(np.maximum(distance2 - along ** 2, 0.0))
    inside = miss <= radius - band
    up = _up(camera, along, dz, distance2, centre, radius)
    coverage = inside.astype(float)
    lit = np.where(inside, up, 0.0)
    glint = np.where(inside, up ** 40, 0.0)
    rows, cols = np.nonzero(np.abs(miss - radius) < band)
    if len(rows):
        n = SUPERSAMPLING ** 2
        su = (us[cols][:, None] + _SAMPLES_U[None, :]).ravel()  # the edge pixels' samples, flat
        sv = (vs[rows][:, None] + _SAMPLES_V[None, :]).ravel()
        along_s, dz_s = rays.along(su, sv)
        hit = distance2 - along_s ** 2 <= radius ** 2
        up_s = np.where(hit, _up(camera, along_s, dz_s, distance2, centre, radius), 0.0)
        coverage[rows, cols] = hit.reshape(-1, n).sum(axis=1) / n
        lit[rows, cols] = up_s.reshape(-1, n).sum(axis=1) / n
        glint[rows, cols] = (up_s ** 40).reshape(-1, n).sum(axis=1) / n
    return coverage, lit, glint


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
            self.a, self.b, self.c = np.linalg.inv(camera.K).T @ camera.R
            self.oa, self.ob, self.occ = float(self.a @ oc), float(self.b @ oc), float(self.c @ oc)

    def along(self, u, v):
        """``d . oc`` [m] and ``d_z`` of the unit rays ``d`` through (u, v) (broadcast)."""
        if self.camera.k1:
            d = self.camera.rays(*np.broadcast_arrays(u, v))
            return d @ self.oc, d[..., 2]
        a, b, c = self.a, self.b, self.c
        wz = u * a[2] + v * b[2] + c[2]
        norm = np.sqrt((u * a[0] + v * b[0] + c[0]) ** 2 + (u * a[1] + v * b[1] + c[1]) ** 2 + wz * wz)
        return (u * self.oa + v * self.ob + self.occ) / norm, wz / norm


def _up(camera, along, dz, distance2, centre, radius):
    """The vertical component of the sphere's surface normal where the rays first hit it
    (clipped to [0, 1]; meaningless for a ray that misses)."""
    depth = along - np.sqrt(np.clip(radius ** 2 - (distance2 - along ** 2), 0, None))
    return np.clip((camera.position[2] + dz * depth - centre[2]) / radius, 0.0, 1.0)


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
    k, start = (int(n) for n in rng.integers(0, (16, _NOISE_SPARE * shape[1])))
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
        window = image[v0:v1, u0:u1].astype(np.float32)
        layer, covered = 0.0, 0.0
        for centre in centres:
            coverage, lit, glint = _sphere_coverage(camera, centre, scene.sphere_radius, u0, u1, v0, v1)
            shade = scene.sphere * (0.85 + 0.15 * np.where(coverage > 0, lit / np.maximum(coverage, 1e-9), 0))
            layer = layer + (shade * coverage + scene.glare * glint) / len(centres)
            covered = covered + coverage / len(centres)
        window = window * (1 - covered) + layer
        if noise is not None:  # the sphere's pixels: the same noise field as the background
            window += covered * camera.noise_std * noise[v0:v1, u0:u1]
        image[v0:v1, u0:u1] = np.clip(np.rint(window), 0, 255).astype(np.uint8)
    if scene.light_gradient:
        gain = 1 + scene.light_gradient * (np.arange(camera.width)[None, :] / camera.width - 0.5)
        image = np.clip(np.rint(image * gain), 0, 255).astype(np.uint8)
    if occluder is not None:
        u0, v0, u1, v1 = occluder
        image[v0:v1, u0:u1] = np.uint8(scene.background)
    return image


def _sphere_box(camera, centre, radius, margin=2):
    """Pixel window [u0, u1) x [v0, v1) holding the sphere's image, or None if outside."""
    pc = camera.to_camera(centre)
    if pc[2] <= radius:
        return None
    # bound the silhouette by projecting points on a box around the sphere
    uv = camera.project(np.asarray(centre) + _BOX_CORNERS * (radius * 1.05))
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - margin
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + margin + 1
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, camera.width), min(v1, camera.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


_BOX_CORNERS = np.array([[dx, dy, dz] for dx in (-1, 1) for dy in (-1, 1) for dz in (-1, 1)], dtype=float)


def _draw_cart_and_rod(image, camera, sphere, cart, scene):
    joint = np.array([cart[0], cart[1], -scene.rod_length])
    # cart: a square at the joint's height; rod: a thick line from the joint to the sphere
    h = scene.cart_half_size
    points = np.array([[cart[0] + sx * h, cart[1] + sy * h, joint[2]] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
                      + [joint, sphere])
    uv = camera.project(points)  # one projection for the six points
    _fill_polygon(image, uv[:4], scene.cart)
    width = max(1.0, camera.focal_px * scene.rod_radius / camera.to_camera(sphere)[2])
    _draw_segment(image, uv[4], uv[5], width, scene.rod)


def _fill_polygon(image, corners, level):
    """Set the pixels whose centres lie inside the convex polygon ``corners`` (n, 2) [px]
    or on its edges, row by row: on row v each edge bounds u from one side."""
    u0, v0 = np.maximum(np.floor(corners.min(axis=0)).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 1, [image.shape[1], image.shape[0]])
    if u0 >= u1 or v0 >= v1:
        return
    a, b = corners, np.roll(corners, -1, axis=0)
    orientation = np.sign(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))
    if orientation == 0:
        return  # a degenerate polygon covers no pixel centre
    # edge k: orientation * ((bx - ax) (v - ay) - (by - ay) (u - ax)) >= 0, i.e. e u <= c
    v = np.arange(v0, v1, dtype=float)
    e = orientation * (b[:, 1] - a[:, 1])[:, None]
    c = orientation * ((b[:, 0] - a[:, 0])[:, None] * (v[None, :] - a[:, 1:2]) + (b[:, 1] - a[:, 1])[:, None] * a[:, 0:1])
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = c / e
    low = np.max(np.where(e < 0, bound, -np.inf), axis=0)
    high = np.min(np.where(e > 0, bound, np.inf), axis=0)
    empty = np.any((e == 0) & (c < 0), axis=0)
    u = np.arange(u0, u1, dtype=float)
    inside = (u[None, :] >= low[:, None]) & (u[None, :] <= high[:, None]) & ~empty[:, None]
    image[v0:v1, u0:u1][inside] = level


def _draw_segment(image, a, b, width, level):
    u0, v0 = np.maximum(np.floor(np.minimum(a, b) - width).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(np.maximum(a, b) + width).astype(int) + 1, [image.shape[1], image.shape[0]])
    if u0 >= u1 or v0 >= v1:
        return
    du = np.arange(u0, u1, dtype=float)[None, :] - a[0]  # pixel centres relative to a, broadcast
    dv = np.arange(v0, v1, dtype=float)[:, None] - a[1]
    d = b - a
    t = np.clip((du * d[0] + dv * d[1]) / max(d @ d, 1e-12), 0, 1)  # the nearest point of the segment
    image[v0:v1, u0:u1][(du - t * d[0]) ** 2 + (dv - t * d[1]) ** 2 <= (width / 2) ** 2] = level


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
