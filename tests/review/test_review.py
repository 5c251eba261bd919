"""Review against images, without Blender: OpenCV-built remap tables against the core, vertical
pairs, rows of rectified points, undistortion and the stereo check on ray-traced image pairs,
bad input, and the undistort / stereo-check subcommands."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from addon.lenses import camera_models, maps
from addon.calibration import document, json_text
from addon.review import rectification, stereo_check
from addon.errors import CalibrationError
from samples import COEFFICIENTS, EXAMPLE
from test_rectification import EUROC, EUROC_COEFFICIENTS, opencv_inputs, points_seen_by_both, camera_points, stereo

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = ROOT / "bin" / "calibration"


def model(name, coefficients, width=640, height=400, f=420.0):
    return camera_models.camera_model_from_json({
        "imageWidth": width, "imageHeight": height, "focalLengthX": f, "focalLengthY": f * 1.002,
        "principalPointX": width / 2 + 3.1, "principalPointY": height / 2 - 2.3, "model": name,
        "distortionCoefficients": list(coefficients)})


TURN = rectification.rotation_from_vector([0.03, -0.05, 0.02])


# --------------------------------------------------------------------------------------------
# remap tables


@pytest.mark.parametrize("key", [k for k in sorted(COEFFICIENTS) if k[0] in ("pinhole", "brown-conrady", "kannala-brandt4")])
@pytest.mark.parametrize("rotation", [None, TURN])
def test_opencv_tables_equal_the_core(key, rotation):
    source = model(key[0], COEFFICIENTS[key], f=300.0 if key[0].startswith("kannala") else 420.0)
    target = camera_models.pinhole(600, 380, 350.0, 350.0, 299.5, 189.5)
    assert maps.opencv_builds(source, target)
    fast = maps.undistort_rectify_map(source, target, rotation)
    core = maps.remap_table(source, target, rotation)
    assert fast.dtype == np.float32 and fast.shape == (380, 600, 2)
    valid = core[..., 0] > -1e4
    assert valid.mean() > 0.9
    assert np.array_equal(fast[..., 0] > -1e4, valid)  # the same pixels have no source pixel
    exact = source.project(rectification.rotate_rows(target.unproject(target.pixel_grid()), np.eye(3) if rotation is None else rotation)).reshape(380, 600, 2)
    assert np.abs(fast[valid] - exact[valid]).max() < 1e-4


def test_tables_mark_what_the_lens_cannot_see():
    # k1 = 0.9, k2 = -1.4: the radial polynomial folds back inside a wide target
    source = model("brown-conrady", [-0.9, 0.4, 0.0, 0.0, 0.0], f=300.0)
    target = camera_models.pinhole(640, 400, 90.0, 90.0, 319.5, 199.5)
    fast = maps.undistort_rectify_map(source, target)
    core = maps.remap_table(source, target)
    valid = core[..., 0] > -1e4
    assert 0.05 < valid.mean() < 0.95
    assert np.array_equal(fast[..., 0] > -1e4, valid)
    assert np.abs(fast[valid] - core[valid]).max() < 1e-4
    # a fisheye whose polynomial folds back at 60 degrees, behind a 74 degree target
    folding = model("kannala-brandt4", [-0.3, 0.0, 0.0, 0.0], f=200.0)
    fast = maps.undistort_rectify_map(folding, target)
    core = maps.remap_table(folding, target)
    valid = core[..., 0] > -1e4
    assert 0.05 < valid.mean() < 0.95
    assert np.array_equal(fast[..., 0] > -1e4, valid)
    assert np.abs(fast[valid] - core[valid]).max() < 1e-4
    # target rays behind a wide fisheye (a 70 degree turn): OpenCV has no pixel there, the core does
    fisheye = model("kannala-brandt4", COEFFICIENTS[("kannala-brandt4", 4)], f=200.0)
    turned = rectification.rotation_from_vector([0.0, math.radians(70), 0.0])
    assert np.array_equal(maps.undistort_rectify_map(fisheye, target, turned),
                          maps.remap_table(fisheye, target, turned))


def test_tables_built_again_are_the_same_and_each_camera_is_checked_for_itself(monkeypatch):
    """The checks' outcomes are kept per set of inputs: a table built again (cheap: OpenCV alone)
    is the table built first, folds and fill included; another camera or rotation is checked
    anew, and a camera OpenCV gets wrong gets the core's table every time."""
    folding = model("kannala-brandt4", [-0.3, 0.0, 0.0, 0.0], f=200.0)  # folds back at 60 degrees
    target = camera_models.pinhole(640, 400, 90.0, 90.0, 319.5, 199.5)
    first = maps.undistort_rectify_map(folding, target, fill=-7.0)
    again = maps.undistort_rectify_map(folding, target, fill=-7.0)
    assert np.array_equal(first, again) and (again == -7.0).any()
    assert np.array_equal(maps.undistort_rectify_map(folding, target, TURN), maps.remap_table(folding, target, TURN, -1.0e5))
    # an OpenCV that computes another model (here: the wrong k1) is caught, once and for all
    source = model("brown-conrady", [-0.2, 0.05, 0.0, 0.0, 0.0], f=420.0)
    small = camera_models.pinhole(300, 190, 175.0, 175.0, 149.5, 94.5)
    real = maps._opencv_coefficients
    monkeypatch.setattr(maps, "_opencv_coefficients", lambda s: (real(s)[0] * 1.01,) + tuple(real(s)[1:]))
    core = maps.remap_table(source, small)
    for _ in range(2):
        assert np.array_equal(maps.undistort_rectify_map(source, small), core)


@pytest.mark.parametrize("key", [("omnidir", 6), ("kannala-brandt18", 18)])
def test_models_opencv_lacks_use_the_core(key):
    source = model(key[0], COEFFICIENTS[key], f=420.0 * (1.9 if key[0] == "omnidir" else 0.7))
    target = camera_models.pinhole(320, 200, 180.0, 180.0, 159.5, 99.5)
    assert not maps.opencv_builds(source, target)
    assert np.array_equal(maps.undistort_rectify_map(source, target, TURN), maps.remap_table(source, target, TURN))
    # kannala-brandt18 without its extra terms is kannala-brandt4: OpenCV builds it
    plain = model("kannala-brandt18", COEFFICIENTS[("kannala-brandt4", 4)] + [0.0] * 14, f=300.0)
    assert maps.opencv_builds(plain, target)
    fast, core = maps.undistort_rectify_map(plain, target, TURN), maps.remap_table(plain, target, TURN)
    assert np.abs(fast - core).max() < 1e-4


def test_fixed_point_maps_rectify_within_a_thirty_second_of_a_pixel():
    calibration = document.load(EXAMPLE)
    result = rectification.stereo_rectify(calibration)
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur((rng.random((800, 1280)) * 255).astype(np.uint8), (0, 0), 3)
    exact = rectification.rectify_images(result, image, image)
    fast = rectification.rectify_images_fast(result, image, image)
    for a, b in zip(exact, fast):
        assert a.shape == b.shape == (800, 1280)
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 3  # 1/32 px steps of a smooth image


# --------------------------------------------------------------------------------------------
# rectified geometry


def vertical_stereo(**kwargs):
    return stereo(translation=(0.0015, -0.10, 0.002), **kwargs)


@pytest.mark.parametrize("relative, translation", [
    ((0.004, -0.007, 0.002), (0.0015, -0.11, -0.0008)),
    ((-0.02, 0.03, 0.01), (-0.02, 0.09, 0.01)),
])
def test_vertical_pairs_match_cv2_stereo_rectify(relative, translation):
    calibration = stereo(relative=relative, translation=translation)
    (k1, k2), (d1, d2), r, t = opencv_inputs(calibration)
    r1, r2, p1, p2, *_ = cv2.stereoRectify(k1, d1, k2, d2, (752, 480), r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    result = rectification.stereo_rectify(calibration)
    assert result.vertical and result.axis == 1
    assert np.abs(result.rotation_left - r1).max() < 1e-9
    assert np.abs(result.rotation_right - r2).max() < 1e-9
    baseline = float(np.linalg.norm(translation))
    assert abs(result.translation[1]) == pytest.approx(baseline, rel=1e-12)
    assert np.abs(result.translation[[0, 2]]).max() < 1e-12
    # OpenCV's P2 puts -f b (or +f b) in row 1 for a vertical pair
    assert p2[1, 3] / p2[1, 1] == pytest.approx(result.projection_right[1, 3] / result.focal, rel=1e-9)
    assert rectification.rectify_file  # the batch form reports it
    assert "epipolar lines are columns" in result.summary()


@pytest.mark.parametrize("make", [
    lambda: stereo(),
    lambda: document.load(EXAMPLE),
    lambda: vertical_stereo(),
])
def test_points_seen_by_both_rectified_cameras_share_a_row(make):
    calibration = make()
    result = rectification.stereo_rectify(calibration)
    points = points_seen_by_both(calibration)
    rectified = result.rectified.cameras
    pixels = []
    for camera in rectified[:2]:
        pinhole = camera_models.camera_model_from_json(camera.to_json())
        pixels.append(pinhole.project(camera_points(camera, points)))
    across = 1 - result.axis  # rows for a horizontal pair, columns for a vertical one
    assert np.abs(pixels[0][:, across] - pixels[1][:, across]).max() < 1e-9
    # and from the original images, through the exact h_k^-1
    original = [camera_models.camera_model_from_json(c.to_json()).project(camera_points(c, points))
                for c in calibration.cameras[:2]]
    via = [result.source_to_rectified(k, original[k]) for k in (0, 1)]
    assert np.abs(via[0][:, across] - via[1][:, across]).max() < 1e-6  # unproject's own 1e-9 px, magnified


# --------------------------------------------------------------------------------------------
# images: a ray-traced textured scene seen through a calibration


TEXTURE = cv2.normalize(cv2.GaussianBlur(np.random.default_rng(1).random((1024, 1024)).astype(np.float32), (0, 0), 1.5),
                        None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def trace(calibration, k, dtype=np.uint8):
    """Camera k's image of two textured planes in front of camera 0 (exact rays, bilinear texture)."""
    cameras = calibration.cameras
    source = camera_models.camera_model_from_json(cameras[k].to_json())
    rays = source.unproject(source.pixel_grid())
    camera_to_imu = np.linalg.inv(cameras[k].imu_to_camera_matrix)
    directions, origin = rays @ camera_to_imu[:3, :3].T, camera_to_imu[:3, 3]
    first = np.linalg.inv(cameras[0].imu_to_camera_matrix)
    forward, right, centre = first[:3, 2], first[:3, 0], first[:3, 3]
    nearest = np.full(len(rays), np.inf)
    texture_xy = np.zeros((len(rays), 2))
    for depth, tilt, extent in ((2.0, 0.0, np.inf), (1.0, 0.4, 0.5)):
        normal = forward + tilt * right
        normal /= np.linalg.norm(normal)
        point = centre + depth * forward
        with np.errstate(all="ignore"):
            s = ((point - origin) @ normal) / (directions @ normal)
        hit = origin + s[:, None] * directions
        a = np.cross(normal, first[:3, 1])
        a /= np.linalg.norm(a)
        b = np.cross(normal, a)
        tu, tv = (hit - point) @ a, (hit - point) @ b
        ok = (s > 0) & (s < nearest) & (np.abs(tu) < extent) & (np.abs(tv) < extent)
        nearest[ok] = s[ok]
        texture_xy[ok] = np.column_stack([tu[ok], tv[ok]]) * 200.0 + 512.0
    table = texture_xy.reshape(source.height, source.width, 2).astype(np.float32)
    # grey beyond the texture: a repeated texture would give false matches that fit an epipolar geometry
    image = cv2.remap(TEXTURE, table, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128)
    return image.astype(np.uint16) * 257 if dtype == np.uint16 else image


def small_pair(model_name="brown-conrady"):
    coefficients = {"brown-conrady": EUROC_COEFFICIENTS, "kannala-brandt4": list(COEFFICIENTS[("kannala-brandt4", 4)])}
    intrinsics = dict(imageWidth=480, imageHeight=300, focalLengthX=400.0, focalLengthY=400.0,
                      principalPointX=241.3, principalPointY=148.2)
    return stereo(model=model_name, coefficients=coefficients[model_name], intrinsics=(intrinsics, intrinsics))


def rotated_about_baseline(calibration, degrees):
    """The same calibration with T_0->1 turned by ``degrees`` about its baseline."""
    cams = calibration.cameras
    left_to_right = cams[1].imu_to_camera_matrix @ np.linalg.inv(cams[0].imu_to_camera_matrix)
    axis = left_to_right[:3, 3] / np.linalg.norm(left_to_right[:3, 3])
    turned = left_to_right.copy()
    turned[:3, :3] = rectification.rotation_from_vector(axis * math.radians(degrees)) @ left_to_right[:3, :3]
    changed = list(cams)
    changed[1] = cams[1].with_changes(imu_to_camera=turned @ cams[0].imu_to_camera_matrix)
    return calibration.with_changes(cameras=changed)


@pytest.mark.parametrize("model_name", ["brown-conrady", "kannala-brandt4"])
def test_stereo_check_of_traced_pairs(tmp_path, model_name):
    calibration = small_pair(model_name)
    left, right = trace(calibration, 0), trace(calibration, 1)
    checked = stereo_check.stereo_check(calibration, [left], [right], tmp_path, names=[("L.png", "R.png")])
    report = checked["report"]
    assert report["passed"] and report["matches"] > 300
    assert report["vertical_disparity_rms_px"] < 0.1
    assert abs(report["vertical_disparity_median_px"]) < 0.05
    for name in ("left_rectified.png", "right_rectified.png", "pair.png", "matches.png", "calibration.json", "report.json"):
        assert (tmp_path / name).is_file()
    written = json.loads((tmp_path / "report.json").read_text())
    assert written["vertical_disparity_rms_px"] == report["vertical_disparity_rms_px"]
    assert document.same_values(document.load(tmp_path / "calibration.json").to_json(),
                                checked["rectification"].rectified.to_json())
    pair = checked["pairs"][0]["figures"]["pair"]
    assert pair.shape == (300, 2 * 480 + 8, 3)
    assert (pair[16, :, 1] > 200).mean() > 0.9 and (pair[16 + 32, :, 1] > 200).mean() > 0.9  # the lines
    # what the review report takes of it
    from addon.review.report import figures as report_figures

    section, pictures = report_figures.stereo_section(checked)
    assert section["passed"] is True
    assert section["numbers"]["vertical_disparity_rms_px"] == report["vertical_disparity_rms_px"]
    assert {"histogram", "pair", "matches"} <= {p.title for p in pictures}
    # the same images, T_0->1 turned 0.2 degrees about the baseline: rows 1.4 px apart
    wrong = stereo_check.stereo_check(rotated_about_baseline(calibration, 0.2), [left], [right])["report"]
    assert wrong["vertical_disparity_rms_px"] > 1.0 and not wrong["passed"]


def test_orb_features_measure_the_same():
    calibration = small_pair()
    left, right = trace(calibration, 0), trace(calibration, 1)
    report = stereo_check.stereo_check(calibration, [left], [right], method="ORB")["report"]
    assert report["method"] == "ORB" and report["passed"] and report["matches"] > 100
    assert report["vertical_disparity_rms_px"] < 0.1
    wrong = stereo_check.stereo_check(rotated_about_baseline(calibration, 0.2), [left], [right], method="ORB")["report"]
    assert wrong["vertical_disparity_rms_px"] > 1.0 and not wrong["passed"]
    with pytest.raises(CalibrationError, match="method must be one of SIFT, ORB"):
        stereo_check.stereo_check(calibration, [left], [right], method="AKAZE")


def test_stereo_check_of_a_vertical_pair_measures_across_columns():
    calibration = stereo(translation=(0.0015, -0.10, 0.002), intrinsics=(
        dict(EUROC, imageWidth=480, imageHeight=300, principalPointX=240.0, principalPointY=150.0),) * 2)
    left, right = trace(calibration, 0), trace(calibration, 1)
    checked = stereo_check.stereo_check(calibration, [left], [right])
    report = checked["report"]
    assert report["epipolar_lines"] == "columns"
    assert report["passed"] and report["vertical_disparity_rms_px"] < 0.1
    points_left, points_right = checked["pairs"][0]["points_left"], checked["pairs"][0]["points_right"]
    assert np.median(np.abs(points_left[:, 1] - points_right[:, 1])) > 3.0  # disparity along the columns
    pair = checked["pairs"][0]["figures"]["pair"]
    assert pair.shape[:2] == (2 * result_height(calibration) + 8, 480)


def result_height(calibration):
    return calibration.cameras[0].image_height


def test_undistorted_image_is_the_pinhole_image():
    calibration = small_pair()
    distorted = trace(calibration, 0, np.uint16)
    undistorted = stereo_check.undistort_image(calibration.cameras[0], distorted, "photo.png")
    assert undistorted.dtype == np.uint16 and undistorted.shape == distorted.shape
    pinhole = calibration.cameras[0].with_changes(model="pinhole", distortion_coefficients=())
    ideal = trace(calibration.with_changes(cameras=[pinhole, calibration.cameras[1]]), 0, np.uint16)
    inner = (slice(30, -30), slice(30, -30))
    difference = np.abs(undistorted[inner].astype(float) - ideal[inner].astype(float)) / 257.0
    assert np.median(difference) < 1.0 and np.percentile(difference, 99) < 8.0


# --------------------------------------------------------------------------------------------
# bad input: an error naming the file and field, nothing written


def test_bad_inputs_name_the_file_and_field(tmp_path):
    calibration = small_pair()
    left, right = trace(calibration, 0), trace(calibration, 1)
    cv2.imwrite(str(tmp_path / "left.png"), left)
    cv2.imwrite(str(tmp_path / "right.png"), right)
    (tmp_path / "text.png").write_text("not an image")
    cv2.imwrite(str(tmp_path / "small.png"), left[:200, :300])
    cv2.imwrite(str(tmp_path / "flat.png"), np.full_like(left, 128))
    out = tmp_path / "out"
    cases = [
        (["missing.png"], ["right.png"], {}, "missing.png", "left", "no such file"),
        (["text.png"], ["right.png"], {}, "text.png", "left", "cannot read"),
        (["left.png"], ["small.png"], {}, "small.png", "cameras[1].imageWidth", "300x200"),
        (["left.png"], ["flat.png"], {}, "left.png", "matches", "feature matches"),
        (["left.png"], ["right.png"], {"right": 5}, None, "cameras", "no right camera 5"),
        (["left.png"], ["right.png", "right.png"], {}, None, "right", "one right image"),
    ]
    for lefts, rights, options, file, field, text in cases:
        with pytest.raises(CalibrationError) as caught:
            stereo_check.stereo_check(calibration, [tmp_path / n for n in lefts], [tmp_path / n for n in rights], out,
                                      **options)
        assert caught.value.file == file and caught.value.path == field and text in caught.value.message
        assert not out.exists()
    with pytest.raises(CalibrationError) as caught:
        stereo_check.undistort_image(calibration.cameras[0], left[:, :100], "cut.png", path="cameras[0]")
    assert str(caught.value).startswith("cut.png: cameras[0].imageWidth: the image is 100x300")


# --------------------------------------------------------------------------------------------
# the subcommands


def run_launcher(*args):
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("BLENDER_USER_RESOURCES", None)
    return subprocess.run([str(LAUNCHER), *map(str, args)], capture_output=True, text=True, env=env, timeout=600)


def test_stereo_check_and_undistort_subcommands(tmp_path):
    calibration = small_pair()
    calib = tmp_path / "pair.json"
    json_text.dump(calibration, calib)
    wrong = tmp_path / "wrong.json"
    json_text.dump(rotated_about_baseline(calibration, 0.2), wrong)
    for k in (0, 1):  # two pairs of the same views, 8 and 16 bits, paired by sorted name
        cv2.imwrite(str(tmp_path / f"left_{k}.png"), trace(calibration, 0, np.uint16 if k else np.uint8))
        cv2.imwrite(str(tmp_path / f"right_{k}.png"), trace(calibration, 1, np.uint16 if k else np.uint8))
    run = run_launcher("stereo-check", calib, "--left", tmp_path / "left_*.png", "--right", tmp_path / "right_*.png",
                       "-o", tmp_path / "out", "--json")
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)  # stdout is exactly one JSON document
    assert report["passed"] is True and report["vertical_disparity_rms_px"] < 0.1
    assert report["matches"] == sum(p["matches"] for p in report["pairs"]) and len(report["pairs"]) == 2
    assert isinstance(report["vertical_disparity_median_px"], float)
    for name in ("pair_001/left_rectified.png", "pair_002/pair.png", "pair_002/matches.png", "histogram.png",
                 "calibration.json", "report.json"):
        assert (tmp_path / "out" / name).is_file(), name
    assert cv2.imread(str(tmp_path / "out/pair_002/left_rectified.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint16

    run = run_launcher("stereo-check", wrong, "--left", tmp_path / "left_0.png", "--right", tmp_path / "right_0.png",
                       "-o", tmp_path / "out-wrong", "--json")
    assert run.returncode == 1
    report = json.loads(run.stdout)
    assert report["passed"] is False and report["vertical_disparity_rms_px"] > 1.0
    assert run_launcher("stereo-check", calib, "--left", "x.png", "-o", tmp_path / "o", "--json").returncode == 2

    photos = [tmp_path / "photo.png", tmp_path / "photo.jpg", tmp_path / "photo.tif"]
    for path, depth in zip(photos, (np.uint16, np.uint8, np.uint16)):
        cv2.imwrite(str(path), cv2.cvtColor(trace(calibration, 1, depth), cv2.COLOR_GRAY2BGR))
    run = run_launcher("undistort", calib, "--camera", 1, *photos, tmp_path / "missing.png", "-o", tmp_path / "und", "--json")
    assert run.returncode == 1
    files = json.loads(run.stdout)["files"]
    assert [f["ok"] for f in files] == [True, True, True, False]
    assert files[3]["error"]["file"] == "missing.png" and files[3]["error"]["path"] == "IMAGE"
    expected = stereo_check.undistort_image(calibration.cameras[1], cv2.imread(str(photos[0]), cv2.IMREAD_UNCHANGED))
    written = cv2.imread(str(tmp_path / "und" / "photo.png"), cv2.IMREAD_UNCHANGED)
    assert written.dtype == np.uint16 and np.array_equal(written, expected)
    assert cv2.imread(str(tmp_path / "und" / "photo.tif"), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    run = run_launcher("undistort", calib, "--camera", 7, photos[0], "-o", tmp_path / "und2", "--json")
    assert run.returncode == 1
    error = json.loads(run.stdout)["files"][0]["error"]
    assert error["file"] == "pair.json" and error["path"] == "cameras" and "no camera 7" in error["message"]


def test_matches_do_not_depend_on_what_used_opencvs_random_numbers_before():
    """FLANN's trees and RANSAC draw from OpenCV's RNG: the stereo check seeds it, so a pair
    gives the same matches whatever ran before in the process (a report in a fresh process and
    the same check in a long test run agreed only by chance)."""
    import cv2

    from addon.review import stereo_check

    stereo = ROOT / "examples" / "stereo"
    left, right = (cv2.imread(str(stereo / name)) for name in ("left.png", "right.png"))
    runs = []
    for draws in (0, 7, 1000):
        cv2.setRNGSeed(draws)
        cv2.randu(np.zeros(draws + 1), 0, 1)  # whatever else used the RNG
        runs.append(stereo_check.match_features(left, right))
    assert len(runs[0][0]) > 100
    for pl, pr in runs[1:]:
        assert np.array_equal(pl, runs[0][0]) and np.array_equal(pr, runs[0][1])
