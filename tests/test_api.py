"""The public Python API (``addon/api.py``, the pip package's ``camera_imu_calibration.api``):
every name documented, in docs/reference/python-api.md's table and nowhere else, and each doing
what it says, against OpenCV where OpenCV has the model (bpy-free: no Blender fixture here)."""

from __future__ import annotations

import glob
import inspect
import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import addon
from addon import api
from addon.calibration.document import same_values

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "reference" / "python-api.md"
EXAMPLES = sorted(glob.glob(str(ROOT / "examples" / "*.json")) + glob.glob(str(ROOT / "examples" / "*" / "*.json")))
EXAMPLE = ROOT / "examples" / "calibration.json"          # kannala-brandt4 stereo, with imuToOutput
STEREO = ROOT / "examples" / "stereo" / "calibration.json"  # brown-conrady stereo
FORMATS_DATA = sorted((ROOT / "tests" / "data" / "formats").glob("*.yaml"))


def documented_names() -> list[str]:
    """The first column of the page's table of every public name, in order."""
    section = PAGE.read_text().split("## Every public name", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"(?m)^\| `(\w+)` \|", section)


# --------------------------------------------------------------------------------------------
# the names


def test_all_is_the_documented_table():
    assert api.__all__ == documented_names()
    assert len(set(api.__all__)) == len(api.__all__)


def test_every_name_exists_and_has_a_docstring():
    source = Path(api.__file__).read_text()
    for name in api.__all__:
        value = getattr(api, name)
        if inspect.isfunction(value) or inspect.isclass(value):
            assert (value.__doc__ or "").strip(), name
            if inspect.isfunction(value):
                assert value.__module__ == api.__name__, f"{name} is no wrapper of api's own"
        else:  # a constant: a #: comment before it
            assert re.search(rf"(?m)^#: .*\n(?:#: .*\n)*{name}\b", source), name
    assert (api.__doc__ or "").strip()


def test_functions_that_raise_say_so():
    for name in ("load", "loads", "validate", "dump", "dumps", "convert", "detect_format", "camera_model",
                 "field_of_view", "undistort_table", "invert_rigid", "camera_to_camera", "compose",
                 "imu_to_output", "stereo_rectify"):
        assert "CalibrationError" in getattr(api, name).__doc__, name


def test_the_package_re_exports_the_api_lazily():
    assert addon.__all__ == api.__all__
    for name in api.__all__:
        assert getattr(addon, name) is getattr(api, name), name
    assert set(api.__all__) <= set(dir(addon))
    with pytest.raises(AttributeError):
        addon.no_such_name  # noqa: B018


def test_importing_the_package_imports_nothing_and_the_api_no_blender():
    """``import camera_imu_calibration`` (here ``addon``, or the installed package) loads no module
    of its own and not numpy; ``import ...api`` loads no bpy and no OpenCV."""
    folder = Path(addon.__file__).resolve().parent
    script = (f"import sys; sys.path.insert(0, {str(folder.parent)!r}); import {folder.name}; "
              f"loaded = sorted(m for m in sys.modules if m.startswith({folder.name!r} + '.') or m == 'numpy'); "
              f"from {folder.name} import api; "
              "print(loaded, [m for m in ('bpy', 'cv2', 'mathutils') if m in sys.modules])")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          cwd=folder.parent)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["[]", "[]"]


# --------------------------------------------------------------------------------------------
# files: the bit-for-bit round trip


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: Path(p).relative_to(ROOT).as_posix())
def test_load_and_write_again_bit_for_bit(path, tmp_path):
    text = Path(path).read_text()
    calibration = api.load(path)
    assert same_values(calibration.to_json(), json.loads(text))
    out = tmp_path / "copy.json"
    api.dump(calibration, out, keep_text=text)
    assert out.read_bytes() == Path(path).read_bytes()
    assert api.dumps(api.loads(text), keep_text=text) == text
    assert api.dumps(api.loads(text.encode()), keep_text=text) == text
    # the canonical layout reads back as the same values, bit for bit
    again = api.loads(api.dumps(calibration))
    assert same_values(again.to_json(), calibration.to_json())
    assert api.validate(json.loads(text)) == calibration
    assert api.validate(calibration) == calibration
    assert api.detect_format(path) == "json"


def test_dump_tells_the_format_from_the_name(tmp_path):
    calibration = api.load(EXAMPLE)
    for name, fmt in (("a.json", "json"), ("a-camchain.yaml", "kalibr"), ("a-camera_info.yaml", "ros"),
                      ("a-stereo.yaml", "opencv")):
        api.dump(calibration, tmp_path / name)
        assert api.detect_format(tmp_path / name) == fmt
        assert (tmp_path / name).read_text() == api.dumps(calibration, fmt)


# --------------------------------------------------------------------------------------------
# formats


def numbers(camera) -> tuple:
    """A camera's values as the formats carry them (brown-conrady's radtan padded to 8)."""
    coefficients = list(camera.distortion_coefficients)
    if camera.model == "brown-conrady" and len(coefficients) == 4:
        coefficients += [0.0] * 4
    return (camera.image_width, camera.image_height, camera.focal_length_x, camera.focal_length_y,
            camera.principal_point_x, camera.principal_point_y, camera.model, coefficients, camera.imu_to_camera)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: Path(p).relative_to(ROOT).as_posix())
def test_to_kalibr_and_back(path, tmp_path):
    read: list[str] = []  # the stereo example's brown-conrady 4, which the SDK does not read
    calibration = api.load(path, warnings=read)
    assert len(read) == sum(c.model == "brown-conrady" and len(c.distortion_coefficients) == 4 for c in calibration.cameras)
    warnings: list[str] = []
    text = api.dumps(calibration, "kalibr", warnings=warnings)
    back = api.loads(text, "kalibr")
    assert [numbers(c) for c in back.cameras] == [numbers(c) for c in calibration.cameras]
    assert same_values([list(numbers(c)) for c in back.cameras], [list(numbers(c)) for c in calibration.cameras])
    assert (calibration.imu_to_output is not None) == any("imuToOutput" in w for w in warnings)
    # the same through files, as the command line's convert
    kalibr_file = tmp_path / "rig-camchain.yaml"
    file_warnings: list[str] = []
    assert api.convert(path, kalibr_file, warnings=file_warnings) == [str(kalibr_file)]
    assert kalibr_file.read_text() == text and file_warnings == read + warnings
    assert api.detect_format(kalibr_file) == "kalibr"
    assert api.convert(kalibr_file, tmp_path / "back.json") == [str(tmp_path / "back.json")]
    assert api.load(tmp_path / "back.json") == back


def test_to_opencv_and_ros_and_back():
    calibration = api.load(STEREO)
    back = api.loads(api.dumps(calibration, "opencv"), "opencv")
    cam0, cam1 = calibration.cameras
    assert [numbers(c)[:8] for c in back.cameras] == [numbers(c)[:8] for c in calibration.cameras]
    # OpenCV stereo holds T_0->1 alone: cam0 is the identity, cam1 T_0->1
    expected = api.camera_to_camera(cam0.imu_to_camera_matrix, cam1.imu_to_camera_matrix)
    assert np.allclose(back.cameras[1].imu_to_camera_matrix, expected, atol=1e-15)
    warnings: list[str] = []
    ros = api.loads(api.dumps(calibration, "ros", camera=1, warnings=warnings), "ros")
    assert numbers(ros.cameras[0])[:6] == numbers(cam1)[:6]
    assert any("imuToCamera" in w for w in warnings)


@pytest.mark.parametrize("path", [p for p in FORMATS_DATA if "april" not in p.name], ids=lambda p: p.name)
def test_other_formats_load_and_write_as_json(path):
    calibration = api.load(path)
    assert api.detect_format(path) in api.FORMATS
    assert api.loads(path.read_text(), file=path.name) == calibration
    assert same_values(api.loads(api.dumps(calibration)).to_json(), calibration.to_json())


def test_convert_writes_a_ros_file_per_camera(tmp_path):
    target = tmp_path / "left.yaml"
    written = api.convert(EXAMPLE, target, "ros")
    assert written == [str(tmp_path / "left_cam0.yaml"), str(tmp_path / "left_cam1.yaml")]
    assert all(Path(p).is_file() for p in written)


# --------------------------------------------------------------------------------------------
# camera models against OpenCV


def opencv_project(calibration_camera, rays) -> np.ndarray:
    model = calibration_camera.model
    k = np.array([[calibration_camera.focal_length_x, 0.0, calibration_camera.principal_point_x],
                  [0.0, calibration_camera.focal_length_y, calibration_camera.principal_point_y], [0.0, 0.0, 1.0]])
    points = np.ascontiguousarray(rays, dtype=np.float64).reshape(-1, 1, 3)
    coefficients = np.array(calibration_camera.distortion_coefficients, dtype=np.float64)
    if model == "kannala-brandt4":
        out, _ = cv2.fisheye.projectPoints(points, np.zeros(3), np.zeros(3), k, coefficients)
    else:
        out, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), k, coefficients)
    return out.reshape(-1, 2)


BROWN_CONRADY_14 = [-0.30, 0.11, 4e-4, -3e-4, -0.018, -0.01, 0.002, 0.0, 1e-3, -2e-4, -8e-4, 1e-4, 0.012, -0.008]


def cameras_opencv_has():
    """(id, Camera): the examples' kannala-brandt4 and brown-conrady cameras, and a 14-coefficient one."""
    out = [("kannala-brandt4", api.load(EXAMPLE).cameras[0]), ("brown-conrady-4", api.load(STEREO).cameras[0])]
    entry = dict(api.load(STEREO).cameras[0].to_json(), imageWidth=1280, imageHeight=800, focalLengthX=760.0,
                 focalLengthY=760.8, principalPointX=640.3, principalPointY=399.7,
                 distortionCoefficients=BROWN_CONRADY_14)
    out.append(("brown-conrady-14", api.validate({"cameras": [entry]}).cameras[0]))
    return out


@pytest.mark.parametrize("camera", [c for _, c in cameras_opencv_has()], ids=[i for i, _ in cameras_opencv_has()])
def test_project_and_unproject_against_opencv(camera):
    model = api.camera_model(camera)
    assert model.model == camera.model and model.width == camera.image_width
    # every 7th pixel of the image: unproject, then OpenCV projects the ray back onto the pixel
    grid = model.pixel_grid()[::7]
    rays = model.unproject(grid)
    seen = np.isfinite(rays).all(axis=1)
    assert seen.mean() > 0.99
    assert np.allclose(np.linalg.norm(rays[seen], axis=1), 1.0, atol=1e-12)
    assert np.abs(opencv_project(camera, rays[seen]) - grid[seen]).max() < 1e-6
    # and the core's projection is OpenCV's
    assert np.abs(model.project(rays[seen]) - opencv_project(camera, rays[seen])).max() < 1e-7
    assert np.allclose(model.camera_matrix, [[camera.focal_length_x, 0, camera.principal_point_x],
                                             [0, camera.focal_length_y, camera.principal_point_y], [0, 0, 1]])


def test_a_camera_dict_gives_the_same_model():
    camera = api.load(EXAMPLE).cameras[1]
    rays = np.array([[0.1, -0.2, 1.0], [0.0, 0.0, 1.0]])
    assert np.array_equal(api.camera_model(camera.to_json()).project(rays), api.camera_model(camera).project(rays))


def test_field_of_view_is_the_lens_outline():
    camera = api.load(EXAMPLE).cameras[0]
    model = api.camera_model(camera)
    fov = api.field_of_view(model, count=64)
    assert fov.pixels.shape[1] == 2 and fov.rays.shape == (len(fov.pixels), 3)
    assert np.allclose(np.linalg.norm(fov.rays, axis=1), 1.0)
    assert np.abs(model.project(fov.rays) - fov.pixels).max() < 1e-6
    angles = np.degrees(np.arctan2(np.hypot(fov.rays[:, 0], fov.rays[:, 1]), fov.rays[:, 2]))
    assert fov.max_angle_deg == pytest.approx(angles.max())
    assert fov.max_angle_deg < np.degrees(model.max_ray_angle)


def test_remap_tables_against_opencv():
    fisheye = api.load(EXAMPLE).cameras[0]
    plain = api.load(STEREO).cameras[0]
    for camera in (fisheye, plain):
        model = api.camera_model(camera)
        target = api.pinhole(camera.image_width, camera.image_height, camera.focal_length_x, camera.focal_length_y,
                             camera.principal_point_x, camera.principal_point_y)
        rotation = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
        table = api.remap_table(model, target, rotation)
        size = (camera.image_width, camera.image_height)
        coefficients = np.array(camera.distortion_coefficients)
        if camera.model == "kannala-brandt4":
            map_x, map_y = cv2.fisheye.initUndistortRectifyMap(model.camera_matrix, coefficients, rotation,
                                                               target.camera_matrix, size, cv2.CV_32FC1)
        else:
            map_x, map_y = cv2.initUndistortRectifyMap(model.camera_matrix, coefficients, rotation,
                                                       target.camera_matrix, size, cv2.CV_32FC1)
        assert table.shape == (camera.image_height, camera.image_width, 2) and table.dtype == np.float32
        assert np.abs(table[..., 0] - map_x).max() < 1e-3 and np.abs(table[..., 1] - map_y).max() < 1e-3
        # undistortion to the camera's own pinhole: its undistort_table, and undistort_image uses it
        assert np.array_equal(api.undistort_table(camera), api.remap_table(model, target))
    image = cv2.imread(str(ROOT / "examples" / "stereo" / "left.png"))
    undistorted = api.undistort_image(plain, image)
    table = api.undistort_table(plain)
    assert np.array_equal(undistorted, cv2.remap(image, table, None, cv2.INTER_LINEAR,
                                                 borderMode=cv2.BORDER_CONSTANT, borderValue=0))


def test_a_preview_table_maps_a_pinhole_render_through_the_lens():
    """remap_table(pinhole, lens): each lens pixel samples the pinhole image where its ray lands."""
    camera = api.load(STEREO).cameras[0]
    lens = api.camera_model(camera)
    render = api.pinhole(640, 400, 300.0, 300.0, 319.5, 199.5)
    table = api.remap_table(render, lens)
    pixels = np.array([[10.0, 20.0], [160.0, 100.0], [300.0, 190.0]])
    expected = render.project(lens.unproject(pixels))
    assert np.abs(table[pixels[:, 1].astype(int), pixels[:, 0].astype(int)] - expected).max() < 1e-3


# --------------------------------------------------------------------------------------------
# the manual's identities


def test_identities():
    calibration = api.load(EXAMPLE)
    imu_to_0, imu_to_1 = (c.imu_to_camera_matrix for c in calibration.cameras)
    t01 = api.camera_to_camera(imu_to_0, imu_to_1)
    assert np.allclose(t01, imu_to_1 @ np.linalg.inv(imu_to_0), atol=1e-14)              # T_0->1
    assert np.allclose(api.imu_to_camera_via(t01, imu_to_0), imu_to_1, atol=1e-14)          # T_IMU->1
    assert np.allclose(api.imu_to_camera_via(api.invert_rigid(t01), imu_to_1), imu_to_0, atol=1e-14)  # T_IMU->0
    assert np.allclose(api.invert_rigid(t01), np.linalg.inv(t01), atol=1e-14)               # T_1->0
    pair = api.describe_camera_to_camera(t01)
    centre_0 = -imu_to_0[:3, :3].T @ imu_to_0[:3, 3]
    centre_1 = -imu_to_1[:3, :3].T @ imu_to_1[:3, 3]
    assert pair.baseline_m == pytest.approx(np.linalg.norm(centre_1 - centre_0), rel=1e-12)
    assert pair.rotation_deg == pytest.approx(np.degrees(np.linalg.norm(cv2.Rodrigues(t01[:3, :3])[0])), abs=1e-9)
    assert isinstance(pair, api.CameraToCamera)


def test_compose_keeps_the_device_pair_on_the_designed_imu():
    device = api.load(ROOT / "examples" / "device.json")
    designed = api.load(ROOT / "examples" / "as-designed.json")
    merged = api.compose(device, designed)
    assert merged.cameras[0].imu_to_camera == designed.cameras[0].imu_to_camera
    assert merged.imu_to_output == designed.imu_to_output
    for index in range(1, len(merged.cameras)):
        merged_pair = api.camera_to_camera(merged.cameras[0].imu_to_camera_matrix, merged.cameras[index].imu_to_camera_matrix)
        device_pair = api.camera_to_camera(device.cameras[0].imu_to_camera_matrix, device.cameras[index].imu_to_camera_matrix)
        assert np.allclose(merged_pair, device_pair, atol=1e-12)
        assert merged.cameras[index].distortion_coefficients == device.cameras[index].distortion_coefficients
    error = api.extrinsic_error(merged.cameras[1].imu_to_camera_matrix, designed.cameras[1].imu_to_camera_matrix)
    assert isinstance(error, api.ExtrinsicError) and error.rotation_limit_deg == 1.0
    same = api.extrinsic_error(designed.cameras[1].imu_to_camera_matrix, designed.cameras[1].imu_to_camera_matrix,
                               indoor=True)
    assert same.ok and same.rotation_deg == 0.0 and same.translation_m == 0.0 and same.rotation_limit_deg == 3.0
    assert same.translation_limit_m >= 0.003


def test_imu_to_output_is_the_manuals_example():
    imu_to_camera = api.load(EXAMPLE).cameras[0].imu_to_camera_matrix
    d, h = 0.12, 0.03
    camera_to_out = np.array([[0, 0, 1, d], [1, 0, 0, 0], [0, 1, 0, h], [0, 0, 0, 1]], dtype=float)
    assert np.array_equal(api.imu_to_output("FRD", imu_to_camera, forward=d, height=h), camera_to_out @ imu_to_camera)
    assert np.array_equal(api.imu_to_output("FLU", imu_to_camera, forward=d, height=h),
                          np.diag([1.0, -1, -1, 1]) @ camera_to_out @ imu_to_camera)
    assert np.array_equal(api.imu_to_output("CAMERA", imu_to_camera), imu_to_camera)
    assert np.array_equal(api.imu_to_output("IMU"), np.eye(4))
    enu_to_ned = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]], dtype=float)
    pose = api.invert_rigid(imu_to_camera)  # any rigid T_Out->ENU
    assert np.array_equal(api.enu_to_ned(pose), enu_to_ned @ pose)
    turned = api.enu_to_ned(pose, orientation_only=True)
    assert np.array_equal(turned[:3, :3], enu_to_ned[:3, :3] @ pose[:3, :3]) and np.array_equal(turned[:3, 3], pose[:3, 3])


# --------------------------------------------------------------------------------------------
# stereo rectification against OpenCV


@pytest.mark.parametrize("path", [EXAMPLE, STEREO], ids=["kannala-brandt4", "brown-conrady"])
def test_stereo_rectify_agrees_with_opencv(path):
    calibration = api.load(path)
    cam0, cam1 = calibration.cameras[:2]
    k0, k1 = (api.camera_model(c).camera_matrix for c in (cam0, cam1))
    d0, d1 = (np.array(c.distortion_coefficients, dtype=np.float64) for c in (cam0, cam1))
    t01 = api.camera_to_camera(cam0.imu_to_camera_matrix, cam1.imu_to_camera_matrix)
    r, t = t01[:3, :3].copy(), t01[:3, 3:].copy()
    size = (cam0.image_width, cam0.image_height)
    if cam0.model == "kannala-brandt4":
        r0, r1, *_ = cv2.fisheye.stereoRectify(k0, d0, k1, d1, size, r, t, flags=cv2.CALIB_ZERO_DISPARITY)
    else:
        r0, r1, *_ = cv2.stereoRectify(k0, d0, k1, d1, size, r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    result = api.stereo_rectify(calibration)
    assert isinstance(result, api.StereoRectification)
    assert np.abs(result.rotation_left - r0).max() < 1e-9 and np.abs(result.rotation_right - r1).max() < 1e-9
    assert result.baseline == pytest.approx(api.describe_camera_to_camera(t01).baseline_m, rel=1e-12)
    # the manual: both cameras the pinhole f_pin, imuToCamera' = g(R_i) . imuToCamera
    for camera, source, rotation in zip(result.rectified.cameras, (cam0, cam1), result.rotations):
        g = np.eye(4)
        g[:3, :3] = rotation
        assert np.array_equal(camera.imu_to_camera_matrix, g @ source.imu_to_camera_matrix)
        assert camera.model == "pinhole" and camera.focal_length_x == camera.focal_length_y == result.focal
    rectified_pair = api.camera_to_camera(*(c.imu_to_camera_matrix for c in result.rectified.cameras[:2]))
    assert np.abs(rectified_pair[:3, :3] - np.eye(3)).max() < 1e-12
    assert rectified_pair[0, 3] == pytest.approx(-result.baseline, rel=1e-12)
    assert same_values(api.loads(api.dumps(result.rectified)).to_json(), result.rectified.to_json())


def test_rectify_images_are_the_remap_of_the_tables():
    result = api.stereo_rectify(api.load(STEREO), alpha=0.5)
    left_image, right_image = (cv2.imread(str(ROOT / "examples" / "stereo" / n)) for n in ("left.png", "right.png"))
    left, right = api.rectify_images(result, left_image, right_image)
    assert left.shape == right.shape == (result.height, result.width, 3)
    assert np.array_equal(left, cv2.remap(left_image, result.maps[0], None, cv2.INTER_LINEAR,
                                          borderMode=cv2.BORDER_CONSTANT, borderValue=0))
    pixels = np.array([[20.0, 30.0], [160.0, 100.0]])
    back = result.source_to_rectified(0, result.rectified_to_source(0, pixels))
    assert np.abs(back - pixels).max() < 1e-9


# --------------------------------------------------------------------------------------------
# errors name the file and the field


def bad_example(tmp_path, name="bad.json", **changes) -> Path:
    data = json.loads(EXAMPLE.read_text())
    data["cameras"][1].update(changes)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_errors_name_the_file_and_the_field(tmp_path):
    with pytest.raises(api.CalibrationError) as caught:
        api.load(bad_example(tmp_path, imageWidth="1280"))
    assert (caught.value.file, caught.value.path) == ("bad.json", "cameras[1].imageWidth")
    assert str(caught.value).startswith("bad.json: cameras[1].imageWidth: ")
    assert isinstance(caught.value, ValueError)

    with pytest.raises(api.CalibrationError) as caught:
        api.loads(bad_example(tmp_path, model="fisheye").read_text(), file="text.json")
    assert (caught.value.file, caught.value.path) == ("text.json", "cameras[1].model")

    data = json.loads(EXAMPLE.read_text())
    data["cameras"][0]["imuToCamera"][3] = [0, 0, 1, 1]
    with pytest.raises(api.CalibrationError) as caught:
        api.validate(data, file="mine.json")
    assert (caught.value.file, caught.value.path) == ("mine.json", "cameras[0].imuToCamera")

    kalibr = tmp_path / "broken-camchain.yaml"
    kalibr.write_text(api.dumps(api.load(EXAMPLE), "kalibr").replace("resolution: [1280, 800]", "resolution: [1280]", 1))
    with pytest.raises(api.CalibrationError) as caught:
        api.load(kalibr)
    assert caught.value.file == "broken-camchain.yaml" and caught.value.path.startswith("cam0.resolution")

    with pytest.raises(api.CalibrationError) as caught:
        api.load(tmp_path / "missing.json")
    assert caught.value.file == "missing.json"
    with pytest.raises(api.CalibrationError) as caught:
        api.convert(tmp_path / "missing.json", tmp_path / "out-camchain.yaml")
    assert caught.value.file == "missing.json"


def test_errors_of_the_other_functions_name_what_is_wrong(tmp_path):
    calibration = api.load(EXAMPLE)
    with pytest.raises(api.CalibrationError) as caught:
        api.dump(calibration, tmp_path / "no-folder" / "out.json")
    assert caught.value.file == "out.json"
    with pytest.raises(api.CalibrationError, match="cannot tell the output format"):
        api.dump(calibration, tmp_path / "out.txt")
    with pytest.raises(api.CalibrationError, match="unknown output format"):
        api.dumps(calibration, "xml")
    omnidir = dict(calibration.cameras[0].to_json(), model="omnidir", distortionCoefficients=[0, 0, 0, 1, 0, 0])
    with pytest.raises(api.CalibrationError) as caught:
        api.dumps(api.validate({"cameras": [omnidir, omnidir]}), "opencv")
    assert caught.value.path == "cameras[0].model"
    with pytest.raises(api.CalibrationError) as caught:
        api.dumps(calibration, "ros", keep_text="{}")
    assert "keep_text" in caught.value.message
    with pytest.raises(api.CalibrationError) as caught:
        api.camera_model(dict(calibration.cameras[0].to_json(), distortionCoefficients=[0.1]), path="cameras[3]")
    assert caught.value.path == "cameras[3].distortionCoefficients"
    with pytest.raises(api.CalibrationError) as caught:
        api.invert_rigid(np.eye(3))
    assert caught.value.path == "a_to_b"
    with pytest.raises(api.CalibrationError) as caught:
        api.compose(calibration, calibration, reference=5)
    assert caught.value.path == "cameras"
    with pytest.raises(api.CalibrationError) as caught:
        api.imu_to_output("NED", calibration.cameras[0].imu_to_camera_matrix)
    assert caught.value.path == "preset"
    with pytest.raises(api.CalibrationError) as caught:
        api.stereo_rectify(calibration, left=0, right=2)
    assert caught.value.path == "cameras"
    with pytest.raises(api.CalibrationError) as caught:
        api.stereo_rectify(calibration.with_changes(cameras=calibration.cameras[:1]))
    assert caught.value.path == "cameras"
    with pytest.raises(api.CalibrationError) as caught:
        api.undistort_image(calibration.cameras[0], np.zeros((10, 10, 3), np.uint8))
    assert "1280" in caught.value.message
