"""The compiled paths of the renderer and the detector (issue 12) give what the numpy and
OpenCV code they replaced gave.

The oracle is that code itself: the digests below are of frames and detections it made
(before the kernels, commit d96bac1), over every option of the renderer and the detector's
modes and outcomes. A change of a pixel or of a detection's last bit fails here.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from ip3d.cosim.vision import detect as detect_module
from ip3d.cosim.vision.camera import Camera, rotation
from ip3d.cosim.vision.detect import SphereDetector, _occlusion_fit
from ip3d.cosim.vision.render import Scene, render_sphere_frame

RADIUS_PX = 700 * 0.02 / 1.2
"""The default camera's sphere image radius [px], as the vision sensor sets it."""


def frame_cases():
    """(name, frame) pairs over the renderer's options: four cameras (default, turned and
    tilted, distorted, noise-free), with and without the cart, motion blur, glare,
    a lighting gradient, an occluder, the sphere at the frame's edge and out of view."""
    cam, tilted = Camera(), Camera(R=rotation(30, 5, -3), position=np.array([0.05, -0.02, 1.1]))
    distorted, quiet = Camera(k1=-0.08), Camera(noise_std=0.0)
    rng = np.random.default_rng(99)
    out = []
    for k in range(24):
        c = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.28, 0.28), rng.uniform(-0.05, 0.0)])
        cart = c[:2] - rng.uniform(-0.12, 0.12, 2)
        camera = (cam, tilted, distorted, quiet)[k % 4]
        out.append((f"pose{k}", render_sphere_frame(camera, c, Scene(), cart=cart, rng=np.random.default_rng([1, k]))))
        out.append((f"bare{k}", render_sphere_frame(camera, c, rng=np.random.default_rng(k) if k % 2 else None)))
    out.append(("blur", render_sphere_frame(cam, [[0.01, 0.0, 0.0], [0.015, 0.002, 0.0], [0.02, 0.004, 0.0]],
                                            cart=(0.0, 0.0), rng=np.random.default_rng(5))))
    out.append(("glare", render_sphere_frame(cam, [0.1, 0.1, 0.0], Scene(glare=60.0), rng=np.random.default_rng(6))))
    out.append(("gradient", render_sphere_frame(cam, [-0.1, 0.05, 0.0], Scene(light_gradient=0.6), cart=(-0.1, 0.0),
                                                rng=np.random.default_rng(7))))
    out.append(("occluder", render_sphere_frame(cam, [0.0, 0.0, 0.0], rng=np.random.default_rng(8),
                                                occluder=(395, 280, 420, 320))))
    out.append(("edge", render_sphere_frame(cam, [0.34, 0.0, 0.0], cart=(0.36, 0.02), rng=np.random.default_rng(9))))
    out.append(("outside", render_sphere_frame(cam, [3.0, 0.0, 0.0], cart=(3.0, 0.0), rng=np.random.default_rng(10))))
    return out


FRAME_DIGESTS = {
    "pose0": "38557bfbe723385e",
    "bare0": "3953af20bbb8bff7",
    "pose1": "9f882077eb0d50cf",
    "bare1": "4da6f2259b79dab5",
    "pose2": "44625e7e7bdcca46",
    "bare2": "686f48757959f789",
    "pose3": "fef881edfc8d2caa",
    "bare3": "40aa147ac879bd44",
    "pose4": "aedcfe1e3116af04",
    "bare4": "ca84a359dcc45815",
    "pose5": "718dc408231f095f",
    "bare5": "237e23a0306d121a",
    "pose6": "8f22164858680a48",
    "bare6": "ef2d6506c79aa301",
    "pose7": "7fcfe39c1c1a2ec6",
    "bare7": "c077436d7bf903ae",
    "pose8": "a8f27deb48817dc6",
    "bare8": "e4791798d8c385b5",
    "pose9": "88acd1e375ce2733",
    "bare9": "129d8400b5d2e20b",
    "pose10": "a7e3ed4b8f947927",
    "bare10": "dd82d6719270e609",
    "pose11": "d0bbd160af71c5aa",
    "bare11": "3944991ae2970b32",
    "pose12": "87d058b2207e4c9f",
    "bare12": "d587a02f5b200f65",
    "pose13": "bb5839f35175898d",
    "bare13": "43a226b984114139",
    "pose14": "26fdd1ac75805638",
    "bare14": "3fe42ff53254b083",
    "pose15": "d395f42ddaa28b2b",
    "bare15": "14f2b58b13975030",
    "pose16": "e1b924ebd0132051",
    "bare16": "d3bb214dcea8d788",
    "pose17": "f4b55d7da7eae692",
    "bare17": "b8c5599d22a7316c",
    "pose18": "035f8d59a84aa549",
    "bare18": "1dce4dfbeaa05dbc",
    "pose19": "24905d1750b3f4ba",
    "bare19": "49a351c7aaef5ee2",
    "pose20": "06f6c415756d0971",
    "bare20": "61550761445896b3",
    "pose21": "284ca36d7af2d5b4",
    "bare21": "31fa995e5656dcd8",
    "pose22": "309a5d989428c67b",
    "bare22": "1b29badb6cd89f53",
    "pose23": "9e8aab9d59083664",
    "bare23": "99bb09bf8e07835c",
    "blur": "2f9c01a8ced62583",
    "glare": "2ef827fc09182a44",
    "gradient": "543a956e65c545f5",
    "occluder": "1484e0ca68ad8c82",
    "edge": "cc367b2a9519e216",
    "outside": "ebd8a9ea6b82b882",
}
"""The first 16 hex digits of each case's sha256, rendered by the numpy renderer."""

DETECTION_DIGEST = "f5c4803a0105d1bdf61e332727947e6089dbfb9dd27f3dfbdf86fa64fa6f07bf"
"""sha256 of the detections (:func:`detections`) by the numpy and OpenCV detector."""


@pytest.fixture(scope="module")
def frames():
    return frame_cases()


def occluded_frames():
    """12 frames of a sphere partly hidden by a dark rectangle (the arc fit's case)."""
    camera = Camera()
    rng = np.random.default_rng(3)
    out = []
    for k in range(12):
        c = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), 0.0])
        u, v = camera.sphere_image_centre(c, 0.02)
        occluder = (int(u) + int(rng.integers(-14, 4)), int(v) - 15, int(u) + 15, int(v) + 15)
        out.append(render_sphere_frame(camera, c, cart=c[:2] + 0.02, rng=np.random.default_rng(k), occluder=occluder))
    return out


def detections(frames):
    """Per frame: a full search, tracking from 3.6 px off, tracking from the frame's centre
    (found, u, v, area to the last bit, mode, reason)."""
    rows = []
    for frame in frames:
        detector = SphereDetector(expected_radius_px=RADIUS_PX)
        for last in (None, "near", "far"):
            if last == "near" and detector.last is not None:
                detector.last = (detector.last[0] + 3.0, detector.last[1] - 2.0)
            elif last == "far":
                detector.last = (400.0, 300.0)
            found = detector.detect(frame)
            rows.append([found.found, repr(found.u), repr(found.v), repr(found.area_px), found.mode, found.reason])
    return rows


def test_the_renderer_gives_the_numpy_renderers_pixels(frames):
    assert [name for name, _ in frames] == list(FRAME_DIGESTS)
    changed = [name for name, frame in frames
               if hashlib.sha256(frame.tobytes()).hexdigest()[:16] != FRAME_DIGESTS[name]]
    assert not changed, f"frames that differ from the numpy renderer's: {changed}"


def test_the_detector_gives_the_numpy_detectors_results(frames):
    rows = detections([frame for _, frame in frames] + occluded_frames())
    assert len(rows) == 198
    outcomes = {(row[0], row[4], row[5].split(" (")[0].split(" of ")[0]) for row in rows}
    # the digest covers every path: found by either mode, the arc fit, each kind of miss
    assert {(True, "tracking", ""), (True, "full", ""), (True, "tracking", "partly occluded: arc fit"),
            (False, "full", "no pixel above the threshold on the scan lines"),
            (False, "full", "bright blob")} <= outcomes
    assert hashlib.sha256(json.dumps(rows).encode()).hexdigest() == DETECTION_DIGEST


def test_a_float_frame_is_detected_as_its_8_bit_values(frames):
    for _, frame in frames[:16]:
        eight, floating = SphereDetector(RADIUS_PX), SphereDetector(RADIUS_PX)
        for _ in range(2):  # a full search, then tracking
            a, b = eight.detect(frame), floating.detect(frame.astype(np.float32))
            assert (a.found, a.mode, a.reason) == (b.found, b.mode, b.reason)
            if a.found:
                assert (a.u, a.v, a.area_px) == (b.u, b.v, b.area_px)


def test_the_components_kernel_numbers_and_measures_as_opencv():
    import cv2

    kernel = detect_module._kernel("_components_kernel")
    rng = np.random.default_rng(0)
    for k in range(200):
        rows, cols = rng.integers(3, 40, 2)
        patch = (rng.random((rows, cols)) * 255).astype(np.uint8)
        level = float(rng.uniform(100, 240))
        if k % 4 == 0:  # equally large components: the first in raster order wins
            patch = np.zeros((rows, cols), np.uint8)
            patch[1::4, 1::4] = 255
        labels = np.empty((rows, cols), dtype=np.int32)
        count, best, area, x, y, w, h = kernel(patch, level, labels, np.empty((rows * cols, 2), dtype=np.int64))
        n, reference = cv2.connectedComponents((patch > level).view(np.uint8), connectivity=4, ltype=cv2.CV_32S)
        assert count == n - 1
        assert np.array_equal(labels, reference)
        if count:
            areas = np.bincount(reference.ravel())[1:]
            assert best == int(np.argmax(areas)) + 1 and area == areas.max()
            ys, xs = np.nonzero(reference == best)
            assert (x, y, w, h) == (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)


def test_the_levels_kernel_gives_the_median_and_maximum():
    kernel = detect_module._kernel("_levels_kernel")
    rng = np.random.default_rng(1)
    for k in range(100):
        rows, cols = rng.integers(3, 30, 2)
        for dtype in (np.uint8, np.float32):
            patch = (rng.random((rows, cols)) * 255).astype(dtype)
            border = np.concatenate((patch[0], patch[-1], patch[1:-1, 0], patch[1:-1, -1]))
            assert kernel(patch, np.empty(2 * (rows + cols), dtype=dtype)) == (float(np.median(border)),
                                                                                float(patch.max()))


def test_the_roundness_kernel_agrees_with_the_circle_fit(frames):
    kernel = detect_module._kernel("_round_outline_kernel")
    checked = {1: 0, 0: 0}
    for frame in [frame for _, frame in frames] + occluded_frames():
        patch = frame.astype(float)
        for level in (60.0, 130.0, 200.0):
            mask = patch > level
            if not 20 < mask.sum() < 5000:
                continue
            ys, xs = np.nonzero(mask)
            blob = mask[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
            decision = kernel(blob, 1.0, 0.85)
            if decision != -1:  # -1: too close to call, the numpy version decides
                assert decision == (1 if _occlusion_fit(blob) is None else 0)
                checked[decision] += 1
    assert checked[1] > 20 and checked[0] > 3, checked
