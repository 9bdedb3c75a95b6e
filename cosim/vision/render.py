"""Synthetic camera frames: the white sphere (optionally the rod and the cart), the
calibration sheet of 7 x 7 white circles. 8-bit greyscale, anti-aliased by supersampling.

Figures not in the paper are [assumptions] given as defaults: sphere radius 2 cm, circle
radius 6 mm, grey levels (background 20, sphere 235, sheet 8, circles 240, table 90).
"""
from __future__ import annotations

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
    """Fraction of each pixel of the window covered by the sphere, and the shading cosine."""
    U, V = _subpixel_grid(u0, u1, v0, v1)
    d = camera.rays(U, V)
    oc = np.asarray(centre) - camera.position
    along = d @ oc
    miss2 = oc @ oc - along ** 2
    hit = miss2 <= radius ** 2
    # surface normal at the visible hit point, for lighting and glare
    depth = along - np.sqrt(np.clip(radius ** 2 - miss2, 0, None))
    normal = (camera.position + d * depth[..., None] - centre) / radius
    up = np.clip(normal[..., 2], 0, 1)
    rows, cols = v1 - v0, u1 - u0
    return _downsample(hit.astype(float), rows, cols), _downsample(hit * up, rows, cols), _downsample(hit * up ** 40, rows, cols)


_NOISE_BANKS: dict = {}


def _noise_field(camera: Camera, rng) -> np.ndarray | None:
    """Unit Gaussian noise over the frame (float32), or None without noise.

    Drawing 480 000 normal numbers per frame would dominate a simulation, so the field is
    one of a bank of 16 independent fields, picked at random and rolled by a random offset
    each frame: white and Gaussian within a frame, uncorrelated between successive frames
    for a detector that looks at a few hundred pixels. The same field serves the
    background and the sphere, so a sphere moved a little sees the same noise (results
    change continuously with the plant's motion).
    """
    if rng is None or not camera.noise_std:
        return None
    shape = (camera.height, camera.width)
    bank = _NOISE_BANKS.get(shape)
    if bank is None:
        bank = np.random.default_rng(12345).standard_normal((16, *shape), dtype=np.float32)
        _NOISE_BANKS.clear()  # one frame size at a time: bound the memory
        _NOISE_BANKS[shape] = bank
    field = bank[rng.integers(16)]
    return np.roll(field, (int(rng.integers(shape[0])), int(rng.integers(shape[1]))), axis=(0, 1))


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
    noise = _noise_field(camera, rng)
    if noise is None:
        image = np.full((camera.height, camera.width), np.uint8(np.clip(round(scene.background), 0, 255)))
    else:
        image = np.clip(np.rint(scene.background + camera.noise_std * noise), 0, 255).astype(np.uint8)
    centres = np.atleast_2d(np.asarray(sphere_centres, dtype=float))
    if cart is not None:
        _draw_cart_and_rod(image, camera, centres[0], np.asarray(cart, dtype=float), scene)
    boxes = [b for b in (_sphere_box(camera, c, scene.sphere_radius) for c in centres) if b is not None]
    if boxes:
        u0, v0 = min(b[0] for b in boxes), min(b[2] for b in boxes)
        u1, v1 = max(b[1] for b in boxes), max(b[3] for b in boxes)
        window = image[v0:v1, u0:u1].astype(np.float32)
        layer = np.zeros_like(window)
        covered = np.zeros_like(window)
        for centre in centres:
            coverage, lit, glint = _sphere_coverage(camera, centre, scene.sphere_radius, u0, u1, v0, v1)
            shade = scene.sphere * (0.85 + 0.15 * np.where(coverage > 0, lit / np.maximum(coverage, 1e-9), 0))
            layer += (shade * coverage + scene.glare * glint) / len(centres)
            covered += coverage / len(centres)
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
    corners = np.array([[dx, dy, dz] for dx in (-1, 1) for dy in (-1, 1) for dz in (-1, 1)]) * radius * 1.05
    uv = camera.project(np.asarray(centre) + corners)
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - margin
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + margin + 1
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, camera.width), min(v1, camera.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


def _draw_cart_and_rod(image, camera, sphere, cart, scene):
    joint = np.array([cart[0], cart[1], -scene.rod_length])
    # cart: a square at the joint's height
    h = scene.cart_half_size
    square = np.array([[cart[0] + sx * h, cart[1] + sy * h, joint[2]] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    _fill_polygon(image, camera.project(square), scene.cart)
    # rod: a thick line from the joint to the sphere
    ends = camera.project(np.array([joint, sphere]))
    width = max(1.0, camera.focal_px * scene.rod_radius / camera.to_camera(sphere)[2])
    _draw_segment(image, ends[0], ends[1], width, scene.rod)


def _fill_polygon(image, corners, level):
    u0, v0 = np.maximum(np.floor(corners.min(axis=0)).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 1, [image.shape[1], image.shape[0]])
    if u0 >= u1 or v0 >= v1:
        return
    U, V = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    inside = np.ones(U.shape, dtype=bool)
    n = len(corners)
    signs = []
    for k in range(n):
        a, b = corners[k], corners[(k + 1) % n]
        signs.append((b[0] - a[0]) * (V - a[1]) - (b[1] - a[1]) * (U - a[0]))
    signs = np.array(signs)
    inside = np.all(signs >= 0, axis=0) | np.all(signs <= 0, axis=0)
    image[v0:v1, u0:u1][inside] = level


def _draw_segment(image, a, b, width, level):
    u0, v0 = np.maximum(np.floor(np.minimum(a, b) - width).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(np.maximum(a, b) + width).astype(int) + 1, [image.shape[1], image.shape[0]])
    if u0 >= u1 or v0 >= v1:
        return
    U, V = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    d = b - a
    t = np.clip(((U - a[0]) * d[0] + (V - a[1]) * d[1]) / max(d @ d, 1e-12), 0, 1)
    dist = np.hypot(U - (a[0] + t * d[0]), V - (a[1] + t * d[1]))
    image[v0:v1, u0:u1][dist <= width / 2] = level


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
