"""Stereo rectification against OpenCV and against the manual's identities."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from addon.calibration import document, json_text
from addon.review import rectification
from addon.lenses import camera_models
from addon.errors import CalibrationError
from samples import EXAMPLE, example, rotation

EUROC = dict(imageWidth=752, imageHeight=480, focalLengthX=458.654, focalLengthY=457.296,
             principalPointX=367.215, principalPointY=248.375)
EUROC_COEFFICIENTS = [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
KB18 = [-0.0421, -0.0024, -0.0156, 0.0080, 0.001, -0.0002, 0.00003, 0.002, 0.0001, -0.00002, 0.5, -0.2, 0.1,
        0.05, 0.3, 0.1, -0.05, 0.02]
OMNIDIR = [-0.1, 0.02, 0.0, 0.9, 0.0003, -0.0002]


def rigid(angles, translation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation(*angles)
    out[:3, 3] = translation
    return out


IMU_TO_LEFT = rigid((0.02, -1.55, 1.6), (0.021, -0.064, 0.009))


def stereo(model="brown-conrady", coefficients=EUROC_COEFFICIENTS, relative=(0.004, -0.007, 0.002),
           translation=(-0.11, 0.0015, -0.0008), intrinsics=(EUROC, EUROC), extra_camera=False):
    """A stereo calibration: left camera, right camera = ``[rotation(relative) | translation] . left``."""
    imu_to_right = rigid(relative, translation) @ IMU_TO_LEFT
    cameras = []
    for matrix, values in zip((IMU_TO_LEFT, imu_to_right), intrinsics):
        cameras.append(dict(values, model=model, distortionCoefficients=list(coefficients),
                            imuToCamera=matrix.tolist(), serialNumber="SN-1"))
    if extra_camera:
        cameras.append(dict(EUROC, model="pinhole", imuToCamera=rigid((0.3, 0.2, 0.1), (0.0, 0.1, 0.0)).tolist()))
    imu_to_output = rigid((0.01, 0.02, 0.03), (0.0, 0.0, 0.04)).tolist()
    return document.parse_calibration({"cameras": cameras, "imuToOutput": imu_to_output, "rig": {"name": "test"}})


def opencv_inputs(calibration, left=0, right=1):
    cams = calibration.cameras
    ks = [camera_models.camera_model_from_json(cams[i].to_json()).camera_matrix for i in (left, right)]
    ds = [np.array(cams[i].distortion_coefficients, dtype=np.float64) for i in (left, right)]
    left_to_right = cams[right].imu_to_camera_matrix @ np.linalg.inv(cams[left].imu_to_camera_matrix)
    # T as a 3x1 column: OpenCV 5 reads a 1-D array as a 1x3 row
    return ks, ds, left_to_right[:3, :3].copy(), left_to_right[:3, 3:].copy()


def rectified_left_to_right(result):
    cams = result.rectified.cameras
    return cams[result.right].imu_to_camera_matrix @ np.linalg.inv(cams[result.left].imu_to_camera_matrix)


def points_seen_by_both(calibration, count=500, seed=1):
    """Random IMU-frame points 0.5 to 10 m in front of the left camera, inside both images."""
    rng = np.random.default_rng(seed)
    cams = calibration.cameras[:2]
    models = [camera_models.camera_model_from_json(c.to_json()) for c in cams]
    pixels = rng.uniform((0, 0), (cams[0].image_width - 1, cams[0].image_height - 1), (count * 3, 2))
    rays = models[0].unproject(pixels)
    in_left = rays * rng.uniform(0.5, 10.0, (len(rays), 1))
    left_to_imu = np.linalg.inv(cams[0].imu_to_camera_matrix)
    in_imu = in_left @ left_to_imu[:3, :3].T + left_to_imu[:3, 3]
    in_right = in_imu @ cams[1].imu_to_camera_matrix[:3, :3].T + cams[1].imu_to_camera_matrix[:3, 3]
    right_pixels = models[1].project(in_right)
    ok = np.isfinite(right_pixels).all(axis=1) & models[1].is_valid_pixel(right_pixels, within_image=True)
    assert ok.sum() >= count
    return in_imu[ok][:count]


def camera_points(camera, points_imu):
    matrix = camera.imu_to_camera_matrix
    return points_imu @ matrix[:3, :3].T + matrix[:3, 3]


# --------------------------------------------------------------------------------------------
# rotations against OpenCV


@pytest.mark.parametrize("relative, translation", [
    ((0.004, -0.007, 0.002), (-0.11, 0.0015, -0.0008)),       # EuRoC-like: 11 cm, ~0.5 degrees
    ((-0.03, 0.05, -0.02), (-0.12, -0.01, 0.02)),              # a few degrees, off-axis baseline
    ((0.001, 0.002, -0.0005), (-0.06, 0.0, 0.0)),
])
def test_rotations_match_cv2_stereo_rectify(relative, translation):
    calibration = stereo(relative=relative, translation=translation)
    (k1, k2), (d1, d2), r, t = opencv_inputs(calibration)
    r1, r2, p1, p2, *_ = cv2.stereoRectify(k1, d1, k2, d2, (752, 480), r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    result = rectification.stereo_rectify(calibration)
    assert np.abs(result.rotation_left - r1).max() < 1e-9
    assert np.abs(result.rotation_right - r2).max() < 1e-9
    baseline = float(np.linalg.norm(translation))
    assert result.baseline == pytest.approx(baseline, rel=1e-12)
    # T'_0->1 is a pure translation along x; sign as P2[0, 3] = -f b of OpenCV
    left_to_right = rectified_left_to_right(result)
    assert np.abs(left_to_right[:3, :3] - np.eye(3)).max() < 1e-12
    assert left_to_right[0, 3] == pytest.approx(-baseline, rel=1e-12)
    assert np.abs(left_to_right[1:3, 3]).max() < 1e-12
    assert p2[0, 3] / p2[0, 0] == pytest.approx(result.projection_right[0, 3] / result.focal, rel=1e-9)
    assert np.allclose(result.translation, left_to_right[:3, 3], atol=1e-12)


def test_rotations_match_cv2_fisheye_stereo_rectify():
    calibration = document.load(EXAMPLE)
    (k1, k2), (d1, d2), r, t = opencv_inputs(calibration)
    r1, r2, *_ = cv2.fisheye.stereoRectify(k1, d1, k2, d2, (1280, 800), r, t, flags=cv2.CALIB_ZERO_DISPARITY)
    result = rectification.stereo_rectify(calibration)
    assert np.abs(result.rotation_left - r1).max() < 1e-9
    assert np.abs(result.rotation_right - r2).max() < 1e-9
    left_to_right = rectified_left_to_right(result)
    assert np.abs(left_to_right[:3, :3] - np.eye(3)).max() < 1e-12
    assert left_to_right[0, 3] == pytest.approx(-np.linalg.norm(t), rel=1e-12)
    assert np.abs(left_to_right[1:3, 3]).max() < 1e-12


def test_rodrigues_helpers_match_cv2():
    rng = np.random.default_rng(3)
    for vector in [*rng.normal(scale=0.7, size=(20, 3)), np.array([1e-9, -2e-9, 3e-9]), np.array([0.0, 3.1, 0.0])]:
        matrix = rectification.rotation_from_vector(vector)
        assert np.abs(matrix - cv2.Rodrigues(vector)[0]).max() < 1e-12
        assert np.abs(rectification.rotation_vector(matrix) - vector).max() < 1e-9


def test_rotation_vector_near_half_turn():
    for angle in (np.pi - 1e-9, np.pi - 1e-4, np.pi):
        vector = np.array([0.3, -0.8, 0.52]) / np.linalg.norm([0.3, -0.8, 0.52]) * angle
        matrix = rectification.rotation_from_vector(vector)
        again = rectification.rotation_from_vector(rectification.rotation_vector(matrix))
        assert np.abs(again - matrix).max() < 1e-9


def test_swapped_pair_keeps_opencv_sign():
    calibration = stereo()
    (k1, k2), (d1, d2), r, t = opencv_inputs(calibration, 1, 0)
    r1, r2, *_ = cv2.stereoRectify(k1, d1, k2, d2, (752, 480), r, t, flags=cv2.CALIB_ZERO_DISPARITY)
    result = rectification.stereo_rectify(calibration, left=1, right=0)
    assert np.abs(result.rotation_left - r1).max() < 1e-9
    assert np.abs(result.rotation_right - r2).max() < 1e-9
    assert result.translation[0] == pytest.approx(result.baseline)
    assert "swap" in result.summary()


# --------------------------------------------------------------------------------------------
# the manual's identities


def test_rectified_calibration_is_g_of_r_times_imu_to_camera():
    calibration = stereo(extra_camera=True)
    result = rectification.stereo_rectify(calibration)
    for index, rot in ((0, result.rotation_left), (1, result.rotation_right)):
        camera = result.rectified.cameras[index]
        g = np.eye(4)
        g[:3, :3] = rot
        assert np.array_equal(camera.imu_to_camera_matrix, g @ calibration.cameras[index].imu_to_camera_matrix)
        assert camera.model == "pinhole" and camera.distortion_coefficients == ()
        assert camera.focal_length_x == camera.focal_length_y == result.focal
        assert (camera.principal_point_x, camera.principal_point_y) == (result.cx, result.cy)
        assert (camera.image_width, camera.image_height) == (752, 480)
        assert camera.extra == {"serialNumber": "SN-1"}
    assert result.rectified.cameras[2] == calibration.cameras[2]
    assert result.rectified.imu_to_output == calibration.imu_to_output
    assert result.rectified.extra == calibration.extra


@pytest.mark.parametrize("make", [lambda: stereo(), lambda: document.load(EXAMPLE)], ids=["brown-conrady", "kannala-brandt4"])
def test_points_land_on_the_same_row_through_the_rectified_calibration(make):
    calibration = make()
    result = rectification.stereo_rectify(calibration)
    points = points_seen_by_both(calibration)
    pin = result.target_model
    rows = []
    for k, index in enumerate((result.left, result.right)):
        # f_rect(r) = f_pin(r) in the imuToCamera' frame ...
        rectified = pin.project(camera_points(result.rectified.cameras[index], points))
        # ... equals f'_k(r) = f_pin(R_k r) in the original frame
        original = pin.project(camera_points(calibration.cameras[index], points) @ result.rotations[k].T)
        assert np.isfinite(rectified).all()
        assert np.abs(rectified - original).max() < 1e-9
        rows.append(rectified[:, 1])
    assert np.abs(rows[0] - rows[1]).max() < 1e-9


@pytest.mark.parametrize("make", [lambda: stereo(), lambda: document.load(EXAMPLE)], ids=["brown-conrady", "kannala-brandt4"])
def test_points_land_on_the_same_row_through_the_maps(make):
    calibration = make()
    result = rectification.stereo_rectify(calibration)
    points = points_seen_by_both(calibration)
    rectified_pixels = []
    for k, index in enumerate((result.left, result.right)):
        source_model = result.source_models[k]
        original = source_model.project(camera_points(calibration.cameras[index], points))
        rectified = result.target_model.project(camera_points(result.rectified.cameras[index], points))
        # h_k(p'_k) = p_k, as a function and as the cv2.remap table (float32, bilinear)
        assert np.abs(result.rectified_to_source(k, rectified) - original).max() < 1e-6
        assert np.abs(result.source_to_rectified(k, original) - rectified).max() < 1e-6
        query = rectified.astype(np.float32).reshape(1, -1, 2)
        looked_up = cv2.remap(result.maps[k], query, None, cv2.INTER_LINEAR).reshape(-1, 2)
        inside = (rectified[:, 0] < result.width - 1) & (rectified[:, 1] < result.height - 1) & (rectified.min(axis=1) > 0)
        assert inside.sum() > len(points) // 2
        assert np.abs(looked_up[inside] - original[inside]).max() < 0.02
        rectified_pixels.append(rectified)
    assert np.abs(rectified_pixels[0][:, 1] - rectified_pixels[1][:, 1]).max() < 1e-9


def test_maps_match_cv2_init_undistort_rectify_map():
    for calibration, init in ((stereo(), cv2.initUndistortRectifyMap),
                              (document.load(EXAMPLE), cv2.fisheye.initUndistortRectifyMap)):
        (k1, k2), (d1, d2), _, _ = opencv_inputs(calibration)
        result = rectification.stereo_rectify(calibration, alpha=0.5)
        for k, (matrix, coefficients) in enumerate(((k1, d1), (k2, d2))):
            size = (result.width, result.height)
            map_x, map_y = init(matrix, coefficients, result.rotations[k], result.camera_matrix, size, cv2.CV_32FC1)
            table = result.maps[k]
            assert np.abs(table[..., 0] - map_x).max() < 1e-3
            assert np.abs(table[..., 1] - map_y).max() < 1e-3


def test_disparity_to_depth_reprojects_points():
    calibration = stereo()
    result = rectification.stereo_rectify(calibration)
    points = points_seen_by_both(calibration, 50)
    left, right = (result.target_model.project(camera_points(result.rectified.cameras[i], points)) for i in (0, 1))
    homogeneous = np.column_stack([left, left[:, 0] - right[:, 0], np.ones(len(points))]) @ result.disparity_to_depth.T
    in_left = camera_points(result.rectified.cameras[0], points)
    assert np.abs(homogeneous[:, :3] / homogeneous[:, 3:] - in_left).max() < 1e-9
    assert (left[:, 0] > right[:, 0]).all()  # positive disparities for a correctly ordered pair


# --------------------------------------------------------------------------------------------
# f_pin: alpha, sizes, overrides


def model_pairs():
    return {
        "brown-conrady": stereo(),
        "kannala-brandt4": document.load(EXAMPLE),
        "kannala-brandt18": stereo("kannala-brandt18", KB18),
        "omnidir": stereo("omnidir", OMNIDIR, intrinsics=[dict(EUROC, focalLengthX=800.0, focalLengthY=800.0)] * 2),
        "doublesphere": stereo("doublesphere", [-0.2114829, 0.5923458],
                               intrinsics=[dict(EUROC, focalLengthX=370.0, focalLengthY=370.0)] * 2),
        "eucm": stereo("eucm", [0.6248751, 1.0431256], intrinsics=[dict(EUROC, focalLengthX=460.0, focalLengthY=460.0)] * 2),
        "different-sizes": stereo(intrinsics=(EUROC, dict(EUROC, imageWidth=640, imageHeight=400,
                                                            principalPointX=318.2, principalPointY=201.7))),
    }


PAIRS = model_pairs()


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_alpha_0_every_rectified_pixel_has_a_source_pixel(name):
    calibration = PAIRS[name]
    result = rectification.stereo_rectify(calibration, alpha=0.0)
    for k, index in enumerate((result.left, result.right)):
        camera = calibration.cameras[index]
        table = result.maps[k]
        assert table.shape == (result.height, result.width, 2)
        assert np.isfinite(table).all()
        assert table[..., 0].min() >= -1e-3 and table[..., 0].max() <= camera.image_width - 1 + 1e-3
        assert table[..., 1].min() >= -1e-3 and table[..., 1].max() <= camera.image_height - 1 + 1e-3
    # and not needlessly small: the box touches the border within a pixel
    wider = rectification.stereo_rectify(calibration, alpha=0.0, focal=result.focal * 0.995)
    assert any((t < -0.5).any() or (t[..., 0] > result.source_models[k].width - 0.5).any()
               or (t[..., 1] > result.source_models[k].height - 0.5).any() for k, t in enumerate(wider.maps))


def border(width, height):
    u, v = np.arange(width, dtype=float), np.arange(height, dtype=float)
    return np.concatenate([np.column_stack([u, np.zeros(width)]), np.column_stack([u, np.full(width, height - 1.0)]),
                           np.column_stack([np.zeros(height), v]), np.column_stack([np.full(height, width - 1.0), v])])


@pytest.mark.parametrize("name", ["brown-conrady", "kannala-brandt4", "different-sizes"])
def test_alpha_1_every_source_border_pixel_is_in_the_rectified_image(name):
    calibration = PAIRS[name]
    result = rectification.stereo_rectify(calibration, alpha=1.0)
    for k, index in enumerate((result.left, result.right)):
        camera = calibration.cameras[index]
        landed = result.source_to_rectified(k, border(camera.image_width, camera.image_height))
        assert np.isfinite(landed).all()
        assert landed[:, 0].min() >= -1e-6 and landed[:, 0].max() <= result.width - 1 + 1e-6
        assert landed[:, 1].min() >= -1e-6 and landed[:, 1].max() <= result.height - 1 + 1e-6


def test_alpha_interpolates_and_overrides():
    calibration = stereo()
    focal = [rectification.stereo_rectify(calibration, alpha=a).focal for a in (0.0, 0.5, 1.0)]
    assert focal[0] > focal[1] > focal[2]
    assert focal[1] == pytest.approx(0.5 * (focal[0] + focal[2]))
    result = rectification.stereo_rectify(calibration, size=(1000, 600), focal=500.0)
    assert (result.width, result.height, result.focal) == (1000, 600, 500.0)
    assert result.maps[1].shape == (600, 1000, 2)
    camera = result.rectified.cameras[1]
    assert (camera.image_width, camera.image_height, camera.focal_length_y) == (1000, 600, 500.0)


def test_principal_point_close_to_opencv_alpha_0():
    calibration = stereo()
    (k1, k2), (d1, d2), r, t = opencv_inputs(calibration)
    _, _, p1, *_ = cv2.stereoRectify(k1, d1, k2, d2, (752, 480), r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    result = rectification.stereo_rectify(calibration)
    # OpenCV's inner rectangle comes from a coarse grid and a fixed principal point: close, not equal
    assert result.focal == pytest.approx(p1[0, 0], rel=0.02)
    assert abs(result.cx - p1[0, 2]) < 5 and abs(result.cy - p1[1, 2]) < 5


def test_wide_fisheye_field_of_view_is_clamped():
    # f = 300 px on a 1280x800 kannala-brandt4: the corners see ~110 degrees off axis
    wide = dict(EUROC, imageWidth=1280, imageHeight=800, focalLengthX=300.0, focalLengthY=300.0,
                principalPointX=640.0, principalPointY=400.0)
    calibration = stereo("kannala-brandt4", [0.01, -0.002, 0.0005, 0.0], intrinsics=(wide, wide))
    assert camera_models.camera_model_from_json(calibration.cameras[0].to_json()).unproject(
        np.array([[0.0, 0.0]]))[0, 2] < 0  # a corner ray beyond 90 degrees
    result = rectification.stereo_rectify(calibration, alpha=1.0)
    # the box around the 75 degree cone: its nearer edges (here top and bottom) are at 75 degrees
    w, h = result.width - 1.0, result.height - 1.0
    edges = result.target_model.unproject(np.array([[w / 2, 0.0], [w / 2, h], [0.0, h / 2], [w, h / 2]]))
    angle = np.degrees(np.arccos(edges[:, 2]))
    assert np.isfinite(result.focal) and result.focal > 0
    assert angle.min() == pytest.approx(rectification.MAX_RAY_ANGLE_DEG, abs=0.5)
    narrow = rectification.stereo_rectify(calibration, alpha=1.0, max_ray_angle_deg=60.0)
    assert narrow.focal > result.focal
    assert np.isfinite(rectification.stereo_rectify(calibration, alpha=0.0).maps[0]).all()


# --------------------------------------------------------------------------------------------
# files and errors


def test_rectify_file_on_the_manual_example(tmp_path):
    out = tmp_path / "rectified.json"
    report = rectification.rectify_file(EXAMPLE, out, alpha=0.0)
    assert report.ok, report.line()
    assert report.outputs == [str(out)]
    loaded = document.load(out)
    result = rectification.stereo_rectify(document.load(EXAMPLE))
    assert loaded == result.rectified  # every number read back bit for bit
    assert loaded.cameras[0].focal_length_x == result.focal == report.details["focalLength"]
    assert loaded.imu_to_output == document.load(EXAMPLE).imu_to_output
    raw = json.loads(out.read_text())
    assert raw["cameras"][1]["model"] == "pinhole" and raw["cameras"][1]["distortionCoefficients"] == []
    assert "baseline" in report.line()


def test_rectify_file_errors_name_file_and_field(tmp_path):
    one = example()
    del one["cameras"][1]
    (tmp_path / "mono.json").write_text(json.dumps(one))
    report = rectification.rectify_file(tmp_path / "mono.json", tmp_path / "out.json")
    assert not report.ok
    assert (report.error.file, report.error.path) == ("mono.json", "cameras")
    assert report.line().startswith(f"FAIL {tmp_path / 'mono.json'}: cameras: ")

    same = example()
    same["cameras"][1]["imuToCamera"] = same["cameras"][0]["imuToCamera"]
    (tmp_path / "same.json").write_text(json.dumps(same))
    report = rectification.rectify_file(tmp_path / "same.json", tmp_path / "out.json")
    assert not report.ok
    assert (report.error.file, report.error.path) == ("same.json", "cameras[1].imuToCamera")
    assert "same.json: cameras[1].imuToCamera: " in str(report.error)
    assert not (tmp_path / "out.json").exists()

    with pytest.raises(CalibrationError) as err:
        rectification.stereo_rectify(document.load(EXAMPLE), alpha=1.5)
    assert "alpha" in str(err.value)
    with pytest.raises(CalibrationError) as err:
        rectification.stereo_rectify(document.load(EXAMPLE), left=0, right=2)
    assert err.value.path == "cameras"


def test_rectify_images_rows_match():
    calibration = stereo()
    result = rectification.stereo_rectify(calibration)
    images = [np.full((480, 752), 200, np.uint8) for _ in range(2)]
    left, right = rectification.rectify_images(result, *images)
    assert left.shape == right.shape == (result.height, result.width)
    assert (left > 0).all() and (right > 0).all()  # alpha = 0: no black border


def test_rectify_is_bit_reproducible(tmp_path):
    """The same input gives the same bytes: call after call, after other work in between
    (remap tables, another pair), and in a fresh process."""
    import subprocess
    import sys

    from addon import batch

    root = EXAMPLE.parents[1]
    texts = set()
    for path in ("examples/calibration.json", "tests/data/formats/kalibr_wiki_chain.yaml"):
        calibration, _ = batch.load_any(root / path)
        outputs = set()
        for alpha in (0.0, 0.5, 0.0, 1.0, 0.0):
            result = rectification.stereo_rectify(calibration, 0, 1, alpha)
            result.maps[0]
            if alpha == 0.0:
                outputs.add(json_text.dumps(result.rectified))
        assert len(outputs) == 1, path
        texts |= outputs
    script = ("import sys; sys.path.insert(0, '.'); from addon import batch; from addon.calibration import json_text; from addon.review import rectification; c, _ = batch.load_any('examples/calibration.json'); print(json_text.dumps(rectification.stereo_rectify(c, 0, 1, 0.0).rectified), end='')")
    fresh = subprocess.run([sys.executable, "-c", script], cwd=root, capture_output=True, text=True, check=True).stdout
    assert fresh in texts
