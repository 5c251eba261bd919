"""The overlap of a stereo pair's fields of view (addon/lenses/stereo_overlap.py): against the volume and
near distance worked out by hand for two parallel pinholes, and against OpenCV's own projection
of the manual's fisheye pair (points sampled at random, and on depth slices)."""

from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pytest

from addon.lenses import stereo_overlap
from addon.lenses.camera_models import camera_model_from_json
from addon.errors import CalibrationError
from addon.geometry.transforms import invert_rigid
from samples import EXAMPLE


def _pinhole(width=641, height=401, focal=400.0) -> dict:
    return dict(model="pinhole", imageWidth=width, imageHeight=height, focalLengthX=focal, focalLengthY=focal,
                principalPointX=(width - 1) / 2, principalPointY=(height - 1) / 2, distortionCoefficients=[])


@pytest.mark.parametrize("baseline, distance", [(0.1, 2.0), (0.065, 0.5)])
def test_parallel_pinholes_by_hand(baseline, distance):
    """Camera 1 at x = b in camera 0's frame, both looking down +z: at depth z the overlap is
    (2 z t - b) wide and 2 z t_v high (t = tan(hfov / 2) of the outermost pixel centres), from
    z0 = b / (2 t); its volume is the integral of that from z0 to the distance."""
    camera = _pinhole()
    model = camera_model_from_json(camera)
    cam0_to_cam1 = np.eye(4)
    cam0_to_cam1[0, 3] = -baseline
    found = stereo_overlap.overlap(model, model, cam0_to_cam1, distance, count=16)
    t = (camera["imageWidth"] - 1 - camera["principalPointX"]) / camera["focalLengthX"]
    t_v = (camera["imageHeight"] - 1 - camera["principalPointY"]) / camera["focalLengthY"]
    near = baseline / (2 * t)

    def primitive(z):
        return 4 * t * t_v * z ** 3 / 3 - baseline * t_v * z ** 2

    assert found.near_m == pytest.approx(near, rel=1e-9)
    assert found.volume_m3 == pytest.approx(primitive(distance) - primitive(near), rel=1e-9)
    assert np.allclose(found.forward, [0, 0, 1]) and np.allclose(found.origin, [baseline / 2, 0, 0])
    # the mesh: every vertex is in both pyramids and in the depth range
    v = found.vertices
    assert len(found.faces) > 0
    assert (np.abs(v[:, 0]) <= t * v[:, 2] + 1e-9).all() and (np.abs(v[:, 0] - baseline) <= t * v[:, 2] + 1e-9).all()
    assert (v[:, 2] >= near - 1e-9).all() and (v[:, 2] <= distance + 1e-9).all()


def test_nothing_in_common_up_to_the_distance():
    model = camera_model_from_json(_pinhole())
    cam0_to_cam1 = np.eye(4)
    cam0_to_cam1[0, 3] = -2.0  # a 2 m baseline, tan(hfov / 2) = 0.8: overlap from 1.25 m on
    found = stereo_overlap.overlap(model, model, cam0_to_cam1, 1.0, count=16)
    assert found.volume_m3 == 0.0 and found.near_m is None and len(found.faces) == 0
    with pytest.raises(CalibrationError, match="distance"):
        stereo_overlap.overlap(model, model, cam0_to_cam1, float("nan"))


def test_a_lens_that_sees_a_point_has_nothing_in_common_with_the_other():
    """An omnidir xi of 1e15 leaves a valid disc 1e-15 wide: its outline's rays are one ray, no
    wedge (it was a ValueError: the smallest of no directions)."""
    from addon.lenses.camera_models import Omnidir, pinhole

    point = Omnidir(64, 40, 34.5, 34.5, 31.3, 20.3, [0.0, 0.0, 0.0, 1e15, 0.0, 0.0])
    cam0_to_cam1 = np.eye(4)
    cam0_to_cam1[0, 3] = -0.1
    found = stereo_overlap.overlap(point, pinhole(64, 40, 34.5, 34.5, 31.3, 20.3), cam0_to_cam1, 1.0, count=16)
    assert found.volume_m3 == 0.0 and found.near_m is None and len(found.faces) == 0


def _seen_by_opencv(camera: dict, points_in_camera: np.ndarray) -> np.ndarray:
    """Which points (camera frame) OpenCV's fisheye model projects into the image, the pixel
    centres' span, in front of the camera."""
    k = np.array([[camera["focalLengthX"], 0, camera["principalPointX"]],
                  [0, camera["focalLengthY"], camera["principalPointY"]], [0, 0, 1.0]])
    d = np.array(camera["distortionCoefficients"], dtype=np.float64)
    pixels, _ = cv2.fisheye.projectPoints(points_in_camera.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, d)
    pixels = pixels.reshape(-1, 2)
    return ((points_in_camera[:, 2] > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] <= camera["imageWidth"] - 1)
            & (pixels[:, 1] >= 0) & (pixels[:, 1] <= camera["imageHeight"] - 1))


def manuals_pair():
    """The manual's example cameras 0 and 1 (JSON), their models and ``T_0->1``."""
    cameras = json.loads(EXAMPLE.read_text())["cameras"][:2]
    imu_to = [np.array(c["imuToCamera"], dtype=np.float64) for c in cameras]
    return cameras, [camera_model_from_json(c) for c in cameras], imu_to[1] @ invert_rigid(imu_to[0])


def seen_by_both(cameras, cam0_to_cam1, distance):
    """Which points (camera 0's frame) OpenCV projects into both images, at a depth from 0 to
    ``distance`` along the pair's forward axis; and that axis's origin and direction."""
    cam1_to_cam0 = invert_rigid(cam0_to_cam1)
    origin = cam1_to_cam0[:3, 3] / 2
    forward = np.array([0, 0, 1.0]) + cam1_to_cam0[:3, 2]
    forward /= np.linalg.norm(forward)

    def in_both(points):
        depth = (points - origin) @ forward
        in_cam1 = points @ cam1_to_cam0[:3, :3] - cam1_to_cam0[:3, 3] @ cam1_to_cam0[:3, :3]  # R^T (p - c)
        return (depth >= 0) & (depth <= distance) & _seen_by_opencv(cameras[0], points) & _seen_by_opencv(cameras[1], in_cam1)

    return in_both, origin, forward


#: a box around the manual's pair's overlap within 0.6 m (the corners' rays reach 63 degrees)
MANUAL_BOX = (np.array([-1.4, -0.8, 0.0]), np.array([1.5, 0.8, 0.62]))


def monte_carlo_volume(in_both, box, points: int, seed: int = 18) -> float:
    low, high = box
    return float(np.prod(high - low)) * in_both(np.random.default_rng(seed).uniform(low, high, (points, 3))).mean()


def test_the_manuals_fisheye_pair_against_opencv():
    """Kannala-Brandt lenses of about 105 degrees, 13 cm apart and turned 0.8 degrees: the volume
    of the overlap within 0.6 m against a Monte Carlo count of the points OpenCV projects into
    both images (1 % at 600,000 points, with the polyhedral cone's chords at 32 rays), and the
    near distance against depth slices 2 mm either side of it."""
    cameras, models, cam0_to_cam1 = manuals_pair()
    distance = 0.6
    found = stereo_overlap.overlap(models[0], models[1], cam0_to_cam1, distance, count=32)
    in_both, origin, forward = seen_by_both(cameras, cam0_to_cam1, distance)
    low, high = MANUAL_BOX
    assert not in_both(np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (0.3, 0.6)])).any()
    assert found.volume_m3 == pytest.approx(monte_carlo_volume(in_both, MANUAL_BOX, 600_000), rel=0.01)
    # the near distance: a slice 2 mm nearer has no point in both (on a 1 mm grid), one 2 mm further has
    grid = np.stack(np.meshgrid(np.linspace(-0.06, 0.2, 261), np.linspace(-0.05, 0.05, 101)), -1).reshape(-1, 2)
    side = np.cross(forward, [0, 1.0, 0])
    side /= np.linalg.norm(side)
    up = np.cross(forward, side)

    def slice_at(depth):
        return origin + forward * depth + grid[:, :1] * side + grid[:, 1:] * up

    assert 0.02 < found.near_m < 0.05
    assert not in_both(slice_at(found.near_m - 0.002)).any() and in_both(slice_at(found.near_m + 0.002)).any()


def test_fast_enough_to_follow_an_edit():
    """The figures alone equal those with the mesh, and 64 rays a cone of the manual's pair take
    well under a second even on a loaded machine (about 40 ms on an idle core; the pairwise
    clipping in Python loops took 3 s): what the scene rebuilds on each edit of a locked pair."""
    _cameras, models, cam0_to_cam1 = manuals_pair()
    start = time.perf_counter()
    figures = stereo_overlap.overlap(*models, cam0_to_cam1, 1.0, 64, mesh=False)
    seconds = time.perf_counter() - start
    with_mesh = stereo_overlap.overlap(*models, cam0_to_cam1, 1.0, 64)
    assert (figures.volume_m3, figures.near_m, figures.rays) == (with_mesh.volume_m3, with_mesh.near_m, 64)
    assert len(figures.faces) == 0 and len(with_mesh.faces) > 1000
    assert seconds < 1.0
