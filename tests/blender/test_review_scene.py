"""Review in Blender, through the operators: the rectified pair as a ghost rig (and its export),
a photo undistorted as the camera's background, and the stereo check of rendered previews of a
textured scene (real Cycles renders through Brown-Conrady and Kannala-Brandt-4 pairs)."""

from __future__ import annotations

import json
import math
import sys

import cv2
import numpy as np
import pytest

from addon.calibration import document, json_text
from addon.review import rectification
from blender_helpers import FLIP, data_snapshot, export_file, import_file, matrix
from review_scene import pair_calibration, textured_scene  # tools/: the README's example pair is made so
from samples import EXAMPLE, same_bits
from test_rectification import stereo
from test_review import rotated_about_baseline

def draw_review_panel(bpy, active) -> list[str]:
    """The labels the Review sub-panel draws with ``active`` active."""
    from types import SimpleNamespace

    from test_scene import _Layout

    panel_class = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_review")
    context = SimpleNamespace(scene=bpy.context.scene, active_object=active)
    assert panel_class.bl_parent_id == "CALIBRATION_PT_sidebar" and panel_class.poll(context)
    log = []
    panel_class.draw(SimpleNamespace(layout=_Layout(log)), context)
    return [entry[1] for entry in log if entry[0] == "label"]


def import_pair(bpy, tmp_path, model_name):
    calibration = pair_calibration(model_name)
    path = tmp_path / f"{model_name}.json"
    json_text.dump(calibration, path)
    import_file(bpy, path)
    return calibration, path


def run_cli(extension, capfd, *args) -> tuple[int, dict]:
    capfd.readouterr()
    code = extension.blender.cli.main([str(a) for a in args])
    out = capfd.readouterr().out
    return code, json.loads(out)


# --------------------------------------------------------------------------------------------
# the rectified pair in the scene


def test_rectify_stereo_adds_a_ghost_rig_that_exports_the_rectified_calibration(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    scene = bpy.context.scene
    imu = bpy.data.objects["imu"]
    camera_before, resolution_before = scene.camera, (scene.render.resolution_x, scene.render.resolution_y)
    assert bpy.ops.calibration.rectify_stereo(alpha=0.0) == {"FINISHED"}

    expected = rectification.stereo_rectify(document.load(EXAMPLE))
    collection = bpy.data.collections["calibration rectified"]
    objects = {o.calibration.role + str(o.calibration.index if o.calibration.role == "CAMERA" else ""): o
               for o in collection.objects if o.calibration.role not in ("AXES", "NONE")}
    assert sorted(objects) == ["CAMERA0", "CAMERA1", "IMU", "OUTPUT"]
    ghost = objects["IMU"]
    assert np.abs(matrix(ghost.matrix_world) - matrix(imu.matrix_world)).max() < 1e-6  # the same IMU pose
    assert scene.camera == camera_before and (scene.render.resolution_x, scene.render.resolution_y) == resolution_before
    for k in (0, 1):
        camera = objects[f"CAMERA{k}"]
        entry = json.loads(camera.calibration.data_json)
        assert entry["model"] == "pinhole" and entry["focalLengthX"] == expected.focal
        assert camera.show_in_front and tuple(camera.color) == pytest.approx((1.0, 0.45, 0.05, 0.3))
        assert bpy.data.objects[f"{camera.name}_fov"].parent == camera  # the pinhole frustum, in the ghost colour
        # the rectified camera is the original turned by R_k: its world pose is imu . imuToCamera'^-1 . flip
        imu_to_camera = np.array(expected.rectified.cameras[k].imu_to_camera)
        world = matrix(imu.matrix_world) @ np.linalg.inv(imu_to_camera) @ FLIP
        assert np.abs(matrix(camera.matrix_world) - world).max() < 1e-5

    figures = json.loads(ghost["calibration_rectification"])
    for k, rotation in enumerate(expected.rotations):
        angle = math.degrees(np.linalg.norm(rectification.rotation_vector(rotation)))
        assert figures["rotations"][k]["angle_deg"] == pytest.approx(angle, rel=1e-12)
    assert figures["baseline_m"] == expected.baseline and figures["focal_px"] == expected.focal
    assert all(0.5 < f <= 1.0 for f in figures["kept_fraction"])
    labels = draw_review_panel(bpy, ghost)
    r0 = rectification.rotation_vector(expected.rotation_left)
    axis = r0 / np.linalg.norm(r0)
    assert f"R_0: {math.degrees(np.linalg.norm(r0)):.4f} deg about ({axis[0]:+.4f}, {axis[1]:+.4f}, {axis[2]:+.4f})" in labels
    assert f"baseline {expected.baseline * 1000:.3f} mm, epipolar lines are rows" in labels
    assert any(label.startswith(f"f_pin {expected.focal:.3f} px") for label in labels)
    assert any(label.startswith("source pixels kept: cam0: ") for label in labels)
    bpy.context.view_layer.objects.active = ghost
    exported = export_file(bpy, tmp_path / "rectified.json")
    assert same_bits(exported, expected.rectified.to_json())

    # again with alpha 1: the rectified rig is updated in place
    assert bpy.ops.calibration.rectify_stereo(alpha=1.0) == {"FINISHED"}
    assert len([c for c in bpy.data.collections if c.name.startswith("calibration rectified")]) == 1
    wide = rectification.stereo_rectify(document.load(EXAMPLE), alpha=1.0)
    assert json.loads(objects["CAMERA0"].calibration.data_json)["focalLengthX"] == wide.focal
    assert json.loads(ghost["calibration_rectification"])["kept_fraction"] == pytest.approx([1.0, 1.0])

    # a pair that cannot be rectified: a message, and nothing changes
    bpy.context.view_layer.objects.active = imu
    before = data_snapshot(bpy)
    with pytest.raises(RuntimeError, match="the left and right camera are the same camera"):
        bpy.ops.calibration.rectify_stereo(left=1, right=1)
    assert data_snapshot(bpy) == before


def test_vertical_pair_is_rectified_with_epipolar_columns(bpy_scene, tmp_path):
    bpy = bpy_scene
    calibration = stereo(translation=(0.0015, -0.10, 0.002))
    json_text.dump(calibration, tmp_path / "vertical.json")
    import_file(bpy, tmp_path / "vertical.json")
    assert bpy.ops.calibration.rectify_stereo() == {"FINISHED"}
    ghost = next(o for o in bpy.data.collections["vertical rectified"].objects if o.calibration.role == "IMU")
    figures = json.loads(ghost["calibration_rectification"])
    assert figures["epipolar_lines"] == "columns"
    expected = rectification.stereo_rectify(calibration)
    assert expected.vertical and abs(expected.translation[1]) == pytest.approx(expected.baseline)
    bpy.context.view_layer.objects.active = ghost
    exported = document.parse_calibration(export_file(bpy, tmp_path / "out.json"))
    left_to_right = exported.cameras[1].imu_to_camera_matrix @ np.linalg.inv(exported.cameras[0].imu_to_camera_matrix)
    assert np.abs(left_to_right[:3, :3] - np.eye(3)).max() < 1e-12 and abs(left_to_right[0, 3]) < 1e-12


# --------------------------------------------------------------------------------------------
# rendered previews of a textured scene


def feature_displacements(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|position in b - position in a| of SIFT features matched between two views of the same
    pinhole (mutual best, ratio test)."""
    sift = cv2.SIFT_create()
    (ka, da), (kb, db) = sift.detectAndCompute(a, None), sift.detectAndCompute(b, None)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    back = {m[0].queryIdx: m[0].trainIdx for m in matcher.knnMatch(db, da, k=1)}
    pairs = [(m.queryIdx, m.trainIdx) for m, n in matcher.knnMatch(da, db, k=2)
             if m.distance < 0.75 * n.distance and back.get(m.trainIdx) == m.queryIdx]
    pa = np.array([ka[i].pt for i, _ in pairs])
    pb = np.array([kb[j].pt for _, j in pairs])
    return np.linalg.norm(pb - pa, axis=1)


def test_stereo_check_of_brown_conrady_previews_and_the_undistorted_photo(bpy_scene, tmp_path, extension, capfd):
    bpy = bpy_scene
    calibration, calib_path = import_pair(bpy, tmp_path, "brown-conrady")
    scene = bpy.context.scene
    cam0 = bpy.data.objects["cam0"]
    textured_scene(bpy, cam0)
    out = tmp_path / "check"
    assert bpy.ops.calibration.stereo_check(directory=str(out), samples=16) == {"FINISHED"}
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] and report["matches"] > 100
    assert report["vertical_disparity_rms_px"] < 0.1
    assert "imu stereo pair" in bpy.data.images and "imu stereo matches" in bpy.data.images
    assert json.loads(bpy.data.objects["imu"]["calibration_stereo_check"])["passed"] is True
    labels = draw_review_panel(bpy, bpy.data.objects["imu"])
    assert "Stereo check passed (SIFT)" in labels
    assert f"RMS {report['vertical_disparity_rms_px']:.3f} px (threshold 0.5), median " \
           f"{report['vertical_disparity_median_px']:+.3f}, p95 {report['vertical_disparity_p95_px']:.3f}" in labels

    # the same previews through the command line: the true calibration passes (exit 0) ...
    code, again = run_cli(extension, capfd, "stereo-check", calib_path, "--left", out / "left.png",
                          "--right", out / "right.png", "-o", tmp_path / "cli", "--json")
    assert code == 0 and again["passed"] and again["vertical_disparity_rms_px"] < 0.1
    # ... one with T_0->1 turned 0.2 degrees about the baseline fails (exit 1)
    wrong = tmp_path / "wrong.json"
    json_text.dump(rotated_about_baseline(calibration, 0.2), wrong)
    code, failed = run_cli(extension, capfd, "stereo-check", wrong, "--left", out / "left.png",
                           "--right", out / "right.png", "-o", tmp_path / "cli-wrong", "--json")
    assert code == 1 and failed["passed"] is False and failed["vertical_disparity_rms_px"] > 1.0

    # the left preview undistorted to cam0's pinhole is what Blender's own camera renders
    bpy.context.view_layer.objects.active = cam0
    assert bpy.ops.calibration.undistort_photo(filepath=str(out / "left.png"), output=str(tmp_path / "und.png")) == {"FINISHED"}
    assert cam0.data.show_background_images
    assert cam0.data.background_images[0].image == bpy.data.images["cam0 undistorted"]
    undistorted = cv2.imread(str(tmp_path / "und.png"), cv2.IMREAD_GRAYSCALE)
    assert undistorted.shape == (200, 320)
    scene.camera = cam0
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False
    scene.render.filepath = str(tmp_path / "pinhole.png")
    assert (scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage) == (320, 200, 100)
    bpy.ops.render.render(write_still=True)
    pinhole = cv2.imread(str(tmp_path / "pinhole.png"), cv2.IMREAD_GRAYSCALE)
    distances = feature_displacements(pinhole, undistorted)
    assert len(distances) > 50
    print(f"feature displacement undistorted preview vs Blender pinhole: median {np.median(distances):.3f} px, "
          f"p90 {np.percentile(distances, 90):.3f} px, {len(distances)} features", file=sys.stderr)
    assert np.median(distances) < 0.3 and np.percentile(distances, 90) < 0.6

    # a 16-bit TIFF: a float image in Blender, the same pixels
    cv2.imwrite(str(tmp_path / "left16.tif"), cv2.imread(str(out / "left.png")).astype(np.uint16) * 257)
    assert bpy.ops.calibration.undistort_photo(filepath=str(tmp_path / "left16.tif")) == {"FINISHED"}
    image = bpy.data.images["cam0 undistorted"]
    assert image.is_float and tuple(image.size) == (320, 200) and len(cam0.data.background_images) == 1
    pixels = np.array(image.pixels[:]).reshape(200, 320, 4)[::-1]
    assert np.abs(pixels[:, :, 0] * 255.0 - undistorted).max() < 1.5  # the 8-bit photo's undistortion, to rounding

    # a photo of another size: refused, naming the file and field, nothing changes
    cv2.imwrite(str(tmp_path / "small.png"), undistorted[:100])
    before = data_snapshot(bpy)
    with pytest.raises(RuntimeError, match=r"small.png: cameras\[0\].imageHeight: the image is 320x100"):
        bpy.ops.calibration.undistort_photo(filepath=str(tmp_path / "small.png"))
    with pytest.raises(RuntimeError, match="missing.png: left: no such file"):
        bpy.ops.calibration.stereo_check(left=str(tmp_path / "missing.png"), right=str(out / "right.png"))
    assert data_snapshot(bpy) == before


def test_stereo_check_of_kannala_brandt_previews(bpy_scene, tmp_path, extension, capfd):
    bpy = bpy_scene
    calibration, calib_path = import_pair(bpy, tmp_path, "kannala-brandt4")
    textured_scene(bpy, bpy.data.objects["cam0"])
    out = tmp_path / "check"
    assert bpy.ops.calibration.stereo_check(directory=str(out), samples=16) == {"FINISHED"}
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] and report["matches"] > 100
    assert report["vertical_disparity_rms_px"] < 0.1
    wrong = tmp_path / "wrong.json"
    json_text.dump(rotated_about_baseline(calibration, 0.2), wrong)
    code, failed = run_cli(extension, capfd, "stereo-check", wrong, "--left", out / "left.png",
                           "--right", out / "right.png", "-o", tmp_path / "cli-wrong", "--json")
    assert code == 1 and failed["passed"] is False and failed["vertical_disparity_rms_px"] > 1.0
