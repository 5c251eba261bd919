"""A real camera's image formation in synthetic recordings (``addon/synthetic/imaging.py``, the
renders in ``blender/recording.py``) and the room around the target (``addon/synthetic/room.py``,
``blender/room.py``).

The renders are tiny (a 64 x 40 pinhole, one frame): a white emissive half-plane 1 m ahead, the
rig sliding sideways at a known speed, so the edge's image position at any time is known. The
edge's position in a row is measured as the integral of darkness in linear light (a blend of
two step images has its edge at the blend of their positions).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from samples import EXAMPLE
from addon.errors import CalibrationError
from addon.synthetic import imaging, recording, room, targets, trajectory
from addon.calibration import document
from addon.synthetic.preview import scaled_camera
from blender_helpers import FLIP, data_snapshot, emissive_material

WIDTH, HEIGHT, FOCAL = 64, 40, 40.0
SPEED = 20.0  # m/s sideways, 1 m from the plane: FOCAL * SPEED = 800 px/s
SAMPLES = 16  # the edge's antialiasing


# --------------------------------------------------------------------------------------------
# the core


@pytest.mark.parametrize("kwargs, option", [
    ({"exposure": -0.001}, "--exposure"), ({"exposure": float("nan")}, "--exposure"),
    ({"readout": 2.0}, "--readout"), ({"read_noise": -1.0}, "--read-noise"), ({"gain": "1"}, "--gain"),
    ({"subframes": 1, "exposure": 0.01}, "--subframes"), ({"subframes": 2.5}, "--subframes"),
    ({"exposure": 0.08, "fps": 20.0}, "--exposure"), ({"readout": 0.06, "exposure": 0.01, "fps": 20.0}, "--readout"),
])
def test_bad_image_formation_options_are_refused_by_name(kwargs, option):
    with pytest.raises(CalibrationError) as err:
        imaging.check(**kwargs)
    assert err.value.path == option or option in str(err.value)


def test_row_weights_expose_each_row_around_its_own_time():
    formation = imaging.check(exposure=0.004, readout=0.02)
    times = imaging.subframe_times(formation, 1.0, 13)
    assert times[0] == pytest.approx(1.0 - 0.012) and times[-1] == pytest.approx(1.012)
    assert times.mean() == pytest.approx(1.0)  # the stamp is the midpoint, readout included
    weights = imaging.row_weights(formation, times, 1.0, HEIGHT)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    mean_time = weights @ times
    expected = 1.0 + (np.arange(HEIGHT) + 0.5) / HEIGHT * 0.02 - 0.01
    np.testing.assert_allclose(mean_time, expected, atol=1e-12)


def test_noise_has_the_asked_standard_deviation_and_is_seeded():
    flat = np.full((400, 500), 100, dtype=np.uint8)
    read = imaging.check(read_noise=3.0)
    noisy = imaging.add_noise(flat, read, seed=1, frame=2, camera=0).astype(float)
    assert noisy.std() == pytest.approx(3.0, rel=0.03) and noisy.mean() == pytest.approx(100.0, abs=0.05)
    shot = imaging.check(gain=0.5, read_noise=1.0)
    noisy = imaging.add_noise(flat, shot, seed=1, frame=2, camera=0).astype(float)
    assert noisy.std() == pytest.approx(np.sqrt(0.5 * 100 + 1.0), rel=0.03)  # shot variance gain * level
    again = imaging.add_noise(flat, shot, seed=1, frame=2, camera=0)
    other = imaging.add_noise(flat, shot, seed=1, frame=2, camera=1)
    assert np.array_equal(again, noisy.astype(np.uint8)) and not np.array_equal(other, again)
    assert imaging.add_noise(flat, imaging.check(), 1, 2, 0) is flat


def test_the_room_holds_the_path_and_its_furniture_hides_nothing(tmp_path):
    (tmp_path / "grid.yaml").write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.04\n"
                                        "tagSpacing: 0.3\n")
    target = targets.load(str(tmp_path / "grid.yaml"))
    for seed in (0, 1, 2):
        plan = recording.make_plan(document.load(str(EXAMPLE)), target, trajectory.check_timing(6.0, 5.0, 500.0),
                                   seed)
        built = room.make_room(plan)
        times = np.linspace(0.0, 6.0, 301)
        points = np.concatenate([room.camera_centres(plan, times), room.target_points(plan)])
        assert np.all(points.min(axis=0) - built.inside.low >= room.MARGIN - 0.02)  # 120 sampled times, the path between
        assert np.all(built.inside.high - points.max(axis=0) >= room.MARGIN - 0.02)  # 120 sampled times, the path between
        assert len(built.furniture) >= 3  # parallax: things at other depths
        assert room.sight_lines_clear(built, plan, times)
        again = room.make_room(plan)  # the same room for the same seed (every shard renders the same)
        assert all(np.array_equal(a.low, b.low) and np.array_equal(a.high, b.high)
                   for a, b in zip(again.furniture, built.furniture, strict=True))
    with pytest.raises(CalibrationError, match="--room-margin"):
        room.make_room(plan, margin=0.0)


# --------------------------------------------------------------------------------------------
# real renders


@pytest.fixture()
def edge_rig(bpy_scene, tmp_path):
    """A 64 x 40 pinhole rig (the IMU frame is the camera's), a white half-plane x > 0 1 m ahead."""
    bpy = bpy_scene
    doc = {"cameras": [{"model": "pinhole", "imageWidth": WIDTH, "imageHeight": HEIGHT, "focalLengthX": FOCAL,
                        "focalLengthY": FOCAL, "principalPointX": 31.5, "principalPointY": 19.5,
                        "distortionCoefficients": [0.0, 0.0, 0.0], "imuToCamera": np.eye(4).tolist()}]}
    path = tmp_path / "edge.json"
    path.write_text(json.dumps(doc))
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    imu, cam0 = bpy.data.objects["imu"], bpy.data.objects["cam0"]
    camera_to_world = np.array(cam0.matrix_world) @ FLIP
    material = emissive_material(bpy, "white")
    corners = [(0.0, -3.0, 1.0), (30.0, -3.0, 1.0), (30.0, 3.0, 1.0), (0.0, 3.0, 1.0)]  # camera frame
    mesh = bpy.data.meshes.new("white half-plane")
    mesh.from_pydata([tuple((camera_to_world @ np.array([*c, 1.0]))[:3]) for c in corners], [], [(0, 1, 2, 3)])
    mesh.materials.append(material)
    plane = bpy.data.objects.new("white half-plane", mesh)
    bpy.context.scene.collection.objects.link(plane)
    bpy.context.scene.view_settings.view_transform = "Standard"  # as record() sets it: white is 255
    base = np.array(imu.matrix_world)
    sideways = camera_to_world[:3, 0]

    def place(times):
        out = []
        for t in times:
            matrix = base.copy()
            matrix[:3, 3] += sideways * SPEED * t
            out.append(matrix)
        return out

    return bpy, imu, [cam0], place


def _edges(gray: np.ndarray) -> np.ndarray:
    """Each row's edge position (columns, pixel centres at whole numbers)."""
    linear = imaging.srgb_to_linear(gray / 255.0)
    return (1.0 - linear).sum(axis=1) - 0.5


def _render(extension, edge_rig, formation, subframes):
    bpy, imu, cameras, place = edge_rig
    import importlib

    recording_render = importlib.import_module(extension.__name__ + ".blender.recording")
    count = formation.subframe_count(10.0) if subframes is None else subframes
    return recording_render.render_formed(bpy.context.scene, imu, cameras, place, formation, 0.0, count,
                                          SAMPLES, 1.0)[0]


def test_motion_blur_spreads_a_moving_edge_over_the_exposure(extension, edge_rig):
    still = _render(extension, edge_rig, imaging.check(), 1)
    still_edge = _edges(still)
    assert still_edge.std() < 0.1 and abs(still_edge.mean() - 31.5) < 0.5  # the edge at the principal point
    exposure = 0.02  # 16 px of motion
    blurred = _render(extension, edge_rig, imaging.check(exposure=exposure, subframes=17), None)
    edge = _edges(blurred)
    assert np.abs(edge - still_edge.mean()).max() < 0.3  # the stamp is the exposure's midpoint
    linear = imaging.srgb_to_linear(blurred / 255.0)
    ramp = ((linear > 0.05) & (linear < 0.95)).sum(axis=1)  # columns partly white
    assert np.all(np.abs(ramp - FOCAL * SPEED * exposure * 0.9) <= 2.0)
    profile = linear.mean(axis=0)
    middle = int(round(still_edge.mean()))
    slope = (profile[middle + 4] - profile[middle - 4]) / 8.0
    assert slope == pytest.approx(1.0 / (FOCAL * SPEED * exposure), rel=0.15)  # a linear ramp in linear light


def test_rolling_shutter_shifts_each_row_by_its_readout_time(extension, edge_rig):
    still_edge = _edges(_render(extension, edge_rig, imaging.check(), 1)).mean()
    readout = 0.02
    edge = _edges(_render(extension, edge_rig, imaging.check(readout=readout, subframes=9), None))
    row_times = (np.arange(HEIGHT) + 0.5) / HEIGHT * readout - readout / 2.0
    expected = still_edge - FOCAL * SPEED * row_times  # the rig moves right: the scene moves left
    assert np.abs(edge - expected).max() < 0.3
    assert edge[0] - edge[-1] == pytest.approx(FOCAL * SPEED * readout * (HEIGHT - 1) / HEIGHT, abs=0.4)


def test_record_command_options_are_refused_by_name(extension, tmp_path, capfd):
    (tmp_path / "grid.yaml").write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.04\n"
                                        "tagSpacing: 0.3\n")
    base = ["record", str(EXAMPLE), "--target", str(tmp_path / "grid.yaml"), "-o", str(tmp_path / "out")]
    for extra, option in ((["--exposure", "-1"], "--exposure"), (["--readout", "0.2"], "--readout"),
                          (["--read-noise", "100"], "--read-noise"), (["--gain", "-0.1"], "--gain"),
                          (["--subframes", "99"], "--subframes")):
        code = extension.blender.cli.cli_handler(base + extra)
        assert code != 0
        captured = capfd.readouterr()
        assert option in captured.out + captured.err
    assert not (tmp_path / "out").exists()


def test_the_room_is_textured_and_gone_afterwards(bpy_scene, tmp_path):
    """The operator with the room: the background is textured (not the grey world), the target
    still in view, and the scene as it was afterwards."""
    bpy = bpy_scene
    doc = json.loads(EXAMPLE.read_text())
    doc["cameras"] = [scaled_camera(camera, 0.05) for camera in doc["cameras"]]  # 64 x 40
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(doc))
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    bpy.context.view_layer.objects.active = bpy.data.objects["imu"]
    (tmp_path / "grid.yaml").write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.04\n"
                                        "tagSpacing: 0.3\n")
    before = data_snapshot(bpy)
    out = tmp_path / "recording"
    assert bpy.ops.calibration.record(directory=str(out), target=str(tmp_path / "grid.yaml"), length=0.5, fps=2.0,
                                      samples=1, room=True, exposure=0.0, read_noise=0.0, gain=0.0) == {"FINISHED"}
    assert data_snapshot(bpy) == before
    import cv2

    for camera in (0, 1):
        gray = cv2.imread(str(sorted((out / "mav0" / f"cam{camera}" / "data").glob("*.png"))[0]), cv2.IMREAD_GRAYSCALE)
        assert (gray > 250).mean() > 0.02  # the target's white (the room is at most 0.85: 237)
        assert gray.std() > 40 and len(np.unique(gray)) > 100  # the room's cells, not a flat grey


def test_auto_fps_keeps_the_image_motion_a_vio_follows(tmp_path):
    """The image motion between frames halves when the frame rate doubles; ``--fps auto`` is the
    lowest rate that keeps it under the limit (the SDK's VIO lost tracking above it)."""
    (tmp_path / "grid.yaml").write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.04\n"
                                        "tagSpacing: 0.3\n")
    target = targets.load(str(tmp_path / "grid.yaml"))
    calibration = document.load(str(EXAMPLE))
    plans = {fps: recording.make_plan(calibration, target, trajectory.check_timing(4.0, fps, 500.0), 0)
             for fps in (10.0, 20.0)}
    slow, fast = (recording.frame_flow(plans[f]) for f in (10.0, 20.0))
    assert slow.shape == (39, 2) and fast.shape == (79, 2)
    if plans[10.0].trajectory.scale == plans[20.0].trajectory.scale:
        assert fast.max() == pytest.approx(slow.max() / 2.0, rel=0.1)
    fps = recording.choose_fps(calibration, target, 4.0, 500.0, 0.0)
    chosen = recording.frame_flow(recording.make_plan(calibration, target, trajectory.check_timing(4.0, fps, 500.0)))
    assert chosen.max() <= recording.MAX_TRACKED_FLOW or fps == recording.AUTO_FPS[-1]
    lower = [f for f in recording.AUTO_FPS if f < fps]
    if lower:
        plan = recording.make_plan(calibration, target, trajectory.check_timing(4.0, lower[-1], 500.0))
        assert recording.frame_flow(plan).max() > recording.MAX_TRACKED_FLOW
