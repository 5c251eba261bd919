"""Occlusion checks: the sampled rays and the mask (no Blender), and the fraction that real
``scene.ray_cast`` finds against what the camera model and plane geometry predict."""

from __future__ import annotations

import importlib
import json
import subprocess

import numpy as np
import pytest

from addon.synthetic import occlusion as core
from addon.lenses.camera_models import camera_model_from_json
from addon.errors import CalibrationError
from blender_helpers import FLIP, data_snapshot, write
from samples import EXAMPLE, example
from test_cli import run_launcher

#: the occluded fraction vs the prediction, as a fraction of the image
TOLERANCE = 0.005


# --------------------------------------------------------------------------------------------
# no Blender


def test_every_kth_pixel_centre_from_the_corner():
    model = camera_model_from_json(example()["cameras"][0])
    grid = core.sample_pixels(model, 4)
    assert grid.shape == (200, 320, 2)
    assert tuple(grid[0, 0]) == (0.0, 0.0) and tuple(grid[-1, -1]) == (1276.0, 796.0)
    assert core.sample_pixels(model, 3).shape == (267, 427, 2)  # ceil(800 / 3), ceil(1280 / 3)
    rays = core.sample_rays(model, 4)
    assert np.abs(model.project(rays.reshape(-1, 3)) - grid.reshape(-1, 2)).max() < 1e-6


def test_mask_and_fraction_count_only_pixels_with_a_ray():
    valid = np.array([[True, True], [True, False]])
    hit = np.array([[True, False], [False, True]])  # a hit without a ray does not count
    result = core.Occlusion(valid, hit, 2, 0.5)
    assert result.pixels == 3 and result.occluded == 1 and result.fraction == pytest.approx(1 / 3)
    assert result.mask().tolist() == [[core.OCCLUDED, core.FREE], [core.FREE, core.NO_RAY]]
    assert result.mask().dtype == np.uint8


@pytest.mark.parametrize("step, distance, field", [(0, 0.5, "step"), (1.5, 0.5, "step"), (True, 0.5, "step"),
                                                   (4, 0.0, "max_distance"), (4, float("nan"), "max_distance"),
                                                   (4, "x", "max_distance")])
def test_bad_options_name_the_option(step, distance, field):
    with pytest.raises(CalibrationError) as caught:
        core.check_options(step, distance)
    assert caught.value.path == field


# --------------------------------------------------------------------------------------------
# in Blender


def _module(extension, name):
    return importlib.import_module(f"{extension.__name__}.{name}")


def _add_plane(bpy, camera_obj, corners_camera):
    """A quad with these four corners in the OpenCV camera frame (metres = scene units here)."""
    camera_to_world = np.array(camera_obj.matrix_world) @ FLIP
    corners = [tuple((camera_to_world @ np.append(c, 1.0))[:3]) for c in corners_camera]
    mesh = bpy.data.meshes.new("plane")
    mesh.from_pydata(corners, [], [(0, 1, 2, 3)])
    obj = bpy.data.objects.new("plane", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.update()
    return obj


def _half_plane(depth, size=10.0):
    """z = depth, y < 0 (the top half of the image), wide enough to cover every ray there."""
    return np.array([[-size, -size, depth], [size, -size, depth], [size, 0.0, depth], [-size, 0.0, depth]])


def _predicted_hits(model, step, depth, max_distance, size=10.0):
    """(rows, cols): where the camera model says the half plane is hit: rays that reach z = depth
    with y < 0 inside the quad, within ``max_distance`` along the ray; and where rays are."""
    rays = core.sample_rays(model, step)
    valid = np.isfinite(rays).all(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = depth / rays[..., 2]
        x, y = t * rays[..., 0], t * rays[..., 1]
        hit = valid & (rays[..., 2] > 0) & (t <= max_distance) & (np.abs(x) <= size) & (y >= -size) & (y < 0)
    return hit, valid


def _predicted(model, step, depth, max_distance, size=10.0):
    """The fraction of the rays that the camera model says hit the half plane, and the rays."""
    hit, valid = _predicted_hits(model, step, depth, max_distance, size)
    return hit.sum() / valid.sum(), valid.sum()


@pytest.fixture()
def rig(bpy_scene, tmp_path):
    bpy = bpy_scene
    assert bpy.ops.import_scene.calibration_json(filepath=str(write(tmp_path, example()))) == {"FINISHED"}
    bpy.context.view_layer.update()
    return bpy, bpy.context.scene.objects["cam0"], camera_model_from_json(example()["cameras"][0])


def test_a_half_plane_in_front_covers_what_the_model_predicts(rig, extension, tmp_path):
    bpy, camera_obj, model = rig
    occlusion_render = _module(extension, "blender.occlusion")
    _add_plane(bpy, camera_obj, _half_plane(0.2))
    expected, pixels = _predicted(model, 4, 0.2, 0.5)
    assert 0.45 < expected < 0.55  # the principal point is near the centre
    before = data_snapshot(bpy)
    result = occlusion_render.check_occlusion(bpy.context.scene, camera_obj, step=4, max_distance=0.5)
    assert data_snapshot(bpy) == before  # nothing in the scene changed
    assert result.pixels == pixels == 320 * 200
    assert abs(result.fraction - expected) <= TOLERANCE
    # every 8th pixel: the same within the tolerance; a whole plane covers everything
    assert abs(occlusion_render.check_occlusion(bpy.context.scene, camera_obj, 8).fraction - expected) <= 2 * TOLERANCE


def test_geometry_beyond_the_distance_does_not_occlude(rig, extension):
    bpy, camera_obj, model = rig
    occlusion_render = _module(extension, "blender.occlusion")
    _add_plane(bpy, camera_obj, _half_plane(0.6))
    scene = bpy.context.scene
    assert occlusion_render.check_occlusion(scene, camera_obj, 4, 0.5).fraction == 0.0
    # nearer than 1 m along the ray: the middle of the top half only (the rays within ~53 degrees)
    expected, _ = _predicted(model, 4, 0.6, 1.0)
    assert 0.1 < expected < 0.5
    assert abs(occlusion_render.check_occlusion(scene, camera_obj, 4, 1.0).fraction - expected) <= TOLERANCE


def test_the_distance_is_in_metres_whatever_the_unit_scale(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    occlusion_render = _module(extension, "blender.occlusion")
    bpy.context.scene.unit_settings.scale_length = 0.001  # millimetres
    assert bpy.ops.import_scene.calibration_json(filepath=str(write(tmp_path, example()))) == {"FINISHED"}
    bpy.context.view_layer.update()
    camera_obj = bpy.context.scene.objects["cam0"]
    model = camera_model_from_json(example()["cameras"][0])
    _add_plane(bpy, camera_obj, _half_plane(600.0, 10000.0))  # 0.6 m in scene units (mm)
    expected, _ = _predicted(model, 4, 0.6, 1.0)
    assert occlusion_render.check_occlusion(bpy.context.scene, camera_obj, 4, 0.5).fraction == 0.0
    assert abs(occlusion_render.check_occlusion(bpy.context.scene, camera_obj, 4, 1.0).fraction - expected) <= TOLERANCE


def test_operator_writes_the_mask(rig, extension, tmp_path):
    import cv2

    bpy, camera_obj, model = rig
    _add_plane(bpy, camera_obj, _half_plane(0.2))
    mask_path = tmp_path / "masks" / "cam0.png"
    assert bpy.ops.calibration.occlusion_check(camera="cam0", step=4, filepath=str(mask_path)) == {"FINISHED"}
    mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
    assert mask.dtype == np.uint8 and mask.shape == (200, 320)
    assert set(np.unique(mask).tolist()) <= {core.FREE, core.NO_RAY, core.OCCLUDED}
    hit, valid = _predicted_hits(model, 4, 0.2, 0.5)
    assert valid.all()  # (grey: see test_mask_and_fraction_count_only_pixels_with_a_ray)
    assert (mask == np.where(hit, core.OCCLUDED, core.FREE)).mean() >= 1 - TOLERANCE
    assert (mask[:, 160][:90] == core.OCCLUDED).all() and (mask[:, 160][110:] == core.FREE).all()
    assert sorted(p.name for p in mask_path.parent.iterdir()) == ["cam0.png"]  # no temporary file left
    # the active object by default; refused for what is not a rig camera
    bpy.context.view_layer.objects.active = camera_obj
    assert bpy.ops.calibration.occlusion_check(step=16) == {"FINISHED"}
    with pytest.raises(RuntimeError, match="not a camera of a calibration rig"):
        bpy.ops.calibration.occlusion_check(camera="imu")
    with pytest.raises(RuntimeError, match="'plane' is not a camera of a calibration rig in scene"):
        bpy.ops.calibration.occlusion_check(camera="plane")
    with pytest.raises(RuntimeError, match="no object named 'nothing'"):
        bpy.ops.calibration.occlusion_check(camera="nothing")


def test_occlusion_file_fails_above_max_fraction_and_on_bad_input(rig, extension, tmp_path):
    bpy, camera_obj, model = rig
    occlusion_render = _module(extension, "blender.occlusion")
    _add_plane(bpy, camera_obj, _half_plane(0.2))
    blend = tmp_path / "device.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    result = occlusion_render.occlusion_file(str(blend), 0, 4, 0.5, str(tmp_path / "mask.png"))
    assert result.ok, result.line()
    report = result.to_json()
    assert abs(report["occluded_fraction"] - _predicted(model, 4, 0.2, 0.5)[0]) <= TOLERANCE
    assert report["camera"] == "cam0" and report["pixels"] == 64000 and report["step"] == 4
    assert report["max_distance"] == 0.5 and result.outputs == [str(tmp_path / "mask.png")]
    failed = occlusion_render.occlusion_file(str(blend), 0, 4, 0.5, max_fraction=0.2)
    assert not failed.ok and "above --max-fraction 20 %" in failed.line()
    assert occlusion_render.occlusion_file(str(blend), 0, 4, 0.5, max_fraction=0.6).ok
    assert "has no camera 7" in occlusion_render.occlusion_file(str(blend), 7).line()
    assert "max_distance" in occlusion_render.occlusion_file(str(blend), 0, 4, -1.0).line()
    assert ".png" in occlusion_render.occlusion_file(str(blend), 0, 4, 0.5, str(tmp_path / "m.jpg")).line()
    bpy.ops.wm.read_homefile(use_empty=True)
    empty = tmp_path / "empty.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(empty))
    line = occlusion_render.occlusion_file(str(empty), 0).line()
    assert line.startswith("FAIL") and "no calibration rig" in line


def test_launcher_reports_one_json_document(tmp_path):
    import cv2

    blend, mask = tmp_path / "rig.blend", tmp_path / "mask.png"
    assert run_launcher("import", EXAMPLE, "-o", blend).returncode == 0
    job = run_launcher("occlusion", blend, "--camera", "1", "--json", "-o", mask)
    assert job.returncode == 0, job.stdout + job.stderr
    report = json.loads(job.stdout)
    assert report["passed"] and report["files"][0]["occluded_fraction"] == 0.0  # nothing near the rig
    assert report["files"][0]["camera"] == "cam1"
    assert cv2.imread(str(mask), cv2.IMREAD_UNCHANGED).shape == (200, 320)
    bad = run_launcher("occlusion", blend, "--camera", "4", "--json")
    assert bad.returncode == 1 and "no camera 4" in json.loads(bad.stdout)["files"][0]["error"]["message"]
    usage = run_launcher("occlusion", blend, "--step", "four", "--json")
    assert usage.returncode == 2 and "usage_error" in json.loads(usage.stdout)


def test_the_field_of_view_cones_are_not_parts_of_the_device(bpy_scene, extension, tmp_path):
    """A camera's own field-of-view cone (and its neighbour's) is a guide: rays pass it."""
    bpy = bpy_scene
    bpy.ops.import_scene.calibration_json(filepath=str(EXAMPLE))
    bpy.context.view_layer.objects.active = bpy.data.objects["imu"]
    assert bpy.ops.calibration.show_field_of_view(distance=0.3) == {"FINISHED"}
    bpy.context.view_layer.update()
    assert "cam0_fov" in bpy.data.objects and "cam1_fov" in bpy.data.objects
    occlusion_render = _module(extension, "blender.occlusion")
    result = occlusion_render.check_occlusion(bpy.context.scene, bpy.data.objects["cam0"], step=16, max_distance=0.5)
    assert result.fraction == 0.0 and result.pixels > 0
