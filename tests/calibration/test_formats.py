"""Tests of addon/formats: Kalibr camchain and target, ROS camera_info, OpenCV stereo YAML.

Published inputs live in tests/data/formats/ (each names where it is published); the only
numbers typed here are the published ones.
"""

from __future__ import annotations

import json
import math
import os
import stat
import struct
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from addon.calibration import formats  # noqa: E402
from addon.errors import CalibrationError  # noqa: E402
from addon.calibration.formats import kalibr, kalibr_target, opencv_stereo, ros_camera_info  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data" / "formats"
EUROC_MSCKF = DATA / "euroc_camchain-imucam_msckf_vio.yaml"
EUROC_OPENVINS = DATA / "euroc_kalibr_imucam_chain_openvins.yaml"
TUMVI = DATA / "tumvi_512_kalibr_imucam_chain_openvins.yaml"
KALIBR_WIKI = DATA / "kalibr_wiki_chain.yaml"
KALIBR_CAMCHAIN = DATA / "kalibr_camchain_camera.yaml"
APRILGRID = DATA / "april_6x6_80x80cm.yaml"
ROS_EUROC = DATA / "euroc_cam0_camera_info.yaml"
OPENCV_EUROC = DATA / "euroc_stereo_opencv.yaml"

# ---- published numbers --------------------------------------------------------------------

# EuRoC MAV dataset, mav0/cam0/sensor.yaml and mav0/cam1/sensor.yaml.
EUROC_INTRINSICS = ([458.654, 457.296, 367.215, 248.375], [457.587, 456.134, 379.999, 255.238])
EUROC_DISTORTION = ([-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
                    [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05])
# T_BS: camera -> body (IMU), the same sensor.yaml files.
EUROC_T_BS = (
    [[0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
     [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
     [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
     [0.0, 0.0, 0.0, 1.0]],
    [[0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556],
     [0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024],
     [-0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038],
     [0.0, 0.0, 0.0, 1.0]],
)
# msckf_vio's Kalibr camchain-imucam for EuRoC: T_cam_imu (IMU -> camera) and cam1 T_cn_cnm1.
EUROC_T_CAM_IMU = (
    [[0.014865542981794, 0.999557249008346, -0.025774436697440, 0.065222909535531],
     [-0.999880929698575, 0.014967213324719, 0.003756188357967, -0.020706385492719],
     [0.004140296794224, 0.025715529947966, 0.999660727177902, -0.008054602460030],
     [0.0, 0.0, 0.0, 1.0]],
    [[0.012555267089103, 0.999598781151433, -0.025389800891747, -0.044901980682509],
     [-0.999755099723116, 0.013011905181504, 0.017900583825251, -0.020569771258915],
     [0.018223771455443, 0.025158836311552, 0.999517347077547, -0.008638135126028],
     [0.0, 0.0, 0.0, 1.0]],
)
EUROC_T_C1_C0 = [[0.999997256477881, 0.002312067192424, 0.000376008102415, -0.110073808127187],
                 [-0.002317135723281, 0.999898048506644, 0.014089835846648, 0.000399121547014],
                 [-0.000343393120525, -0.014090668452714, 0.999900662637729, -0.000853702503357],
                 [0.0, 0.0, 0.0, 1.0]]

# TUM-VI 512x512, Kalibr camchain-imucam as published by OpenVINS (config/tum_vi).
TUMVI_INTRINSICS = ([190.97847715128717, 190.9733070521226, 254.93170605935475, 256.8974428996504],
                    [190.44236969414825, 190.4344384721956, 252.59949716835982, 254.91723064636983])
TUMVI_DISTORTION = ([0.0034823894022493434, 0.0007150348452162257, -0.0020532361418706202,
                     0.00020293673591811182],
                    [0.0034003170790442797, 0.001766278153469831, -0.00266312569781606,
                     0.0003299517423931039])
TUMVI_T_CAM_IMU = (
    [[-0.9995250378696743, 0.029615343885863205, -0.008522328211654736, 0.04727988224914392],
     [0.0075019185074052044, -0.03439736061393144, -0.9993800792498829, -0.047443232143367084],
     [-0.02989013031643309, -0.998969345370175, 0.03415885127385616, -0.0681999605066297],
     [0.0, 0.0, 0.0, 1.0]],
    [[-0.9995110484978581, 0.030299116376600627, -0.0077218830287333565, -0.053697434688869734],
     [0.008104079263822521, 0.012511643720192351, -0.9998888851620987, -0.046131737923635924],
     [-0.030199136245891378, -0.9994625667418545, -0.012751072573940885, -0.07149261284195751],
     [0.0, 0.0, 0.0, 1.0]],
)

# Kalibr wiki "YAML formats" example: cam1 omni [xi, fu, fv, pu, pv], radtan, T_cam_imu, T_cn_cnm1.
WIKI_OMNI_INTRINSICS = [0.80065662, 833.006, 830.345, 373.850, 253.749]
WIKI_OMNI_DISTORTION = [-0.33518750, 0.13211436, 0.00055967, 0.00057686]
WIKI_T_CAM1_IMU = [[0.01567142, 0.99978002, -0.01393948, -0.03997419],
                   [-0.99966203, 0.01595569, 0.02052137, -0.01735854],
                   [0.02073927, 0.01361317, 0.99969223, 0.00326019],
                   [0.0, 0.0, 0.0, 1.0]]
WIKI_T_C1_C0 = [[0.99998854, 0.00216014, 0.00427195, -0.11003785],
                [-0.00221074, 0.99992702, 0.01187697, 0.00045792],
                [-0.00424598, -0.01188627, 0.99992034, -0.00064487],
                [0.0, 0.0, 0.0, 1.0]]


# ---- helpers ----------------------------------------------------------------------------


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def assert_same_bits(a, b, path="document"):
    """Same structure, equal ints and strings, and floats equal bit for bit."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), path
        for key in a:
            assert_same_bits(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: {a} vs {b}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_bits(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert isinstance(b, float) and bits(a) == bits(b), f"{path}: {a!r} vs {b!r}"
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} vs {b!r}"


def random_rigid(rng) -> list[list[float]]:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    matrix = np.eye(4)
    matrix[:3, :3] = q
    matrix[:3, 3] = rng.normal(scale=0.1, size=3)
    return matrix.tolist()


def awkward(rng, n, scale=1e-3) -> list[float]:
    """Doubles that need all 17 digits (and one that needs repr's exponent form)."""
    values = (rng.normal(size=n) * scale).tolist()
    values[0] = 1e-05 if n > 1 else values[0]
    return values


def camera(rng, model, coefficients, imu_to_camera=None, size=(1280, 800)):
    return {
        "imageWidth": size[0], "imageHeight": size[1],
        "focalLengthX": 689.9600212721717 + rng.normal(), "focalLengthY": 689.7791814512566 + rng.normal(),
        "principalPointX": 625.7728119663589 + rng.normal(), "principalPointY": 0.1 + 0.2 + 406.0,
        "model": model, "distortionCoefficients": coefficients,
        "imuToCamera": imu_to_camera if imu_to_camera is not None else random_rigid(rng),
    }


def representable_cameras(rng):
    """One camera of each model Kalibr can hold, in the form reading Kalibr gives back."""
    k = awkward(rng, 4)
    return [
        camera(rng, "pinhole", []),
        camera(rng, "brown-conrady", [k[0], k[1], k[2], -0.0, 0.0, 0.0, 0.0, 0.0]),
        camera(rng, "kannala-brandt4", awkward(rng, 4, 1e-2)),
        camera(rng, "omnidir", [k[1], k[2], 0.0, 0.8006566200000001, k[3], k[0]]),
    ]


def error_of(call, *args, **kwargs) -> CalibrationError:
    with pytest.raises(CalibrationError) as info:
        call(*args, **kwargs)
    return info.value


def write(tmp_path, name, text) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---- Kalibr: published files ---------------------------------------------------------------


def test_euroc_msckf_camchain_gives_published_numbers():
    document = kalibr.load(EUROC_MSCKF)
    assert len(document["cameras"]) == 2
    for n, cam in enumerate(document["cameras"]):
        assert (cam["imageWidth"], cam["imageHeight"]) == (752, 480)
        assert [cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"],
                cam["principalPointY"]] == EUROC_INTRINSICS[n]
        assert cam["model"] == "brown-conrady"
        assert cam["distortionCoefficients"] == EUROC_DISTORTION[n] + [0.0, 0.0, 0.0, 0.0]
        assert cam["imuToCamera"] == EUROC_T_CAM_IMU[n]
        # The Kalibr T_cam_imu is the inverse of the dataset's T_BS (12 published digits).
        np.testing.assert_allclose(np.linalg.inv(cam["imuToCamera"]), EUROC_T_BS[n], rtol=0, atol=1e-11)
    cam0, cam1 = (np.array(c["imuToCamera"]) for c in document["cameras"])
    np.testing.assert_allclose(cam1 @ np.linalg.inv(cam0), EUROC_T_C1_C0, rtol=0, atol=1e-14)


def test_euroc_openvins_t_imu_cam_is_inverted():
    document = kalibr.load(EUROC_OPENVINS)
    for n, cam in enumerate(document["cameras"]):
        assert [cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"],
                cam["principalPointY"]] == EUROC_INTRINSICS[n]
        assert cam["distortionCoefficients"][:4] == EUROC_DISTORTION[n]
        # Rigid inverse: R^T exactly, -R^T t (the published R is orthonormal to ~1e-12 only).
        t_bs = np.array(EUROC_T_BS[n])
        imu_to_camera = np.array(cam["imuToCamera"])
        assert imu_to_camera[:3, :3].tolist() == t_bs[:3, :3].T.tolist()
        np.testing.assert_allclose(imu_to_camera[:3, 3], -t_bs[:3, :3].T @ t_bs[:3, 3], rtol=0, atol=1e-17)
        np.testing.assert_allclose(imu_to_camera @ t_bs, np.eye(4), rtol=0, atol=1e-12)
        np.testing.assert_allclose(cam["imuToCamera"], EUROC_T_CAM_IMU[n], rtol=0, atol=1e-11)


def test_tumvi_camchain_gives_published_numbers():
    document = kalibr.load(TUMVI)
    assert len(document["cameras"]) == 2
    for n, cam in enumerate(document["cameras"]):
        assert (cam["imageWidth"], cam["imageHeight"]) == (512, 512)
        assert cam["model"] == "kannala-brandt4"
        assert [cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"],
                cam["principalPointY"]] == TUMVI_INTRINSICS[n]
        assert_same_bits(cam["distortionCoefficients"], TUMVI_DISTORTION[n])
        assert_same_bits(cam["imuToCamera"], TUMVI_T_CAM_IMU[n])


def test_kalibr_wiki_omni_radtan_and_t_cam_imu_precedence():
    cam0, cam1 = kalibr.load(KALIBR_WIKI)["cameras"]
    xi, fu, fv, pu, pv = WIKI_OMNI_INTRINSICS
    k1, k2, p1, p2 = WIKI_OMNI_DISTORTION
    assert cam1["model"] == "omnidir"
    assert [cam1["focalLengthX"], cam1["focalLengthY"], cam1["principalPointX"], cam1["principalPointY"]] \
        == [fu, fv, pu, pv]
    assert cam1["distortionCoefficients"] == [k1, k2, 0.0, xi, p1, p2]
    assert cam1["imuToCamera"] == WIKI_T_CAM1_IMU  # T_cam_imu wins over T_cn_cnm1
    relative = np.array(cam1["imuToCamera"]) @ np.linalg.inv(cam0["imuToCamera"])
    np.testing.assert_allclose(relative, WIKI_T_C1_C0, rtol=0, atol=1e-7)  # published to 8 digits


def test_camchain_without_imu_puts_cam0_at_identity():
    (cam,) = kalibr.load(KALIBR_CAMCHAIN)["cameras"]
    assert cam["imuToCamera"] == np.eye(4).tolist()
    assert cam["model"] == "kannala-brandt4"
    assert [cam["focalLengthX"], cam["focalLengthY"]] == [277.95596230891084, 278.4167467580337]
    assert cam["distortionCoefficients"] == [-0.005908650672531068, 0.01587953759563821,
                                             -0.024196671184075886, 0.015501252412920248]


def test_t_cn_cnm1_chains_from_the_previous_camera():
    rng = np.random.default_rng(1)
    imu_to_cam0, cam1_from_cam0, cam2_from_cam1 = (random_rigid(rng) for _ in range(3))
    text = f"""
cam0: {{camera_model: pinhole, intrinsics: [1.0, 1.0, 1.0, 1.0], distortion_model: none,
        distortion_coeffs: [], resolution: [4, 4], T_cam_imu: {imu_to_cam0}}}
cam1: {{camera_model: pinhole, intrinsics: [1.0, 1.0, 1.0, 1.0], distortion_model: none,
        resolution: [4, 4], T_cn_cnm1: {cam1_from_cam0}}}
cam2: {{camera_model: pinhole, intrinsics: [1.0, 1.0, 1.0, 1.0], distortion_model: none,
        resolution: [4, 4], T_cn_cnm1: {cam2_from_cam1}}}
"""
    cams = kalibr.read_kalibr(text)["cameras"]
    assert_same_bits(cams[0]["imuToCamera"], imu_to_cam0)
    expected1 = np.array(cam1_from_cam0) @ imu_to_cam0
    np.testing.assert_allclose(cams[1]["imuToCamera"], expected1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(cams[2]["imuToCamera"], np.array(cam2_from_cam1) @ expected1, rtol=0, atol=1e-15)


# ---- Kalibr: lossless both ways ---------------------------------------------------------------


def test_json_kalibr_json_is_bit_exact_for_every_representable_model():
    rng = np.random.default_rng(7)
    document = {"cameras": representable_cameras(rng)}
    text = kalibr.write_kalibr(document)
    assert_same_bits(kalibr.read_kalibr(text), document)
    # Kalibr itself reads with PyYAML's safe_load: every number must be a float there too.
    plain = yaml.safe_load(text)
    assert all(isinstance(x, float) for x in plain["cam1"]["distortion_coeffs"])
    assert bits(plain["cam1"]["distortion_coeffs"][0]) == bits(document["cameras"][1]["distortionCoefficients"][0])


def test_json_kalibr_json_normalises_equivalent_forms():
    rng = np.random.default_rng(8)
    k = awkward(rng, 5)
    cams = [camera(rng, "brown-conrady", k[:4]), camera(rng, "brown-conrady", k[:4] + [0.0]),
            camera(rng, "kannala-brandt18", k[:4] + [0.0] * 14), camera(rng, "pinhole", [0.0, 0.0, 0.0]),
            camera(rng, "pinhole", [k[0], k[1], 0.0])]
    back = kalibr.read_kalibr(kalibr.write_kalibr({"cameras": cams}))["cameras"]
    assert [c["model"] for c in back] == ["brown-conrady", "brown-conrady", "kannala-brandt4", "pinhole",
                                          "brown-conrady"]
    assert_same_bits(back[0]["distortionCoefficients"], k[:4] + [0.0] * 4)
    assert_same_bits(back[1]["distortionCoefficients"], k[:4] + [0.0] * 4)
    assert_same_bits(back[2]["distortionCoefficients"], k[:4])
    assert back[3]["distortionCoefficients"] == []
    assert_same_bits(back[4]["distortionCoefficients"], [k[0], k[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("path", [EUROC_MSCKF, EUROC_OPENVINS, TUMVI, KALIBR_WIKI, KALIBR_CAMCHAIN])
def test_kalibr_json_kalibr_keeps_every_number(path):
    document = kalibr.load(path)
    text = kalibr.write_kalibr(document)
    assert_same_bits(kalibr.read_kalibr(text), document)
    assert kalibr.write_kalibr(kalibr.read_kalibr(text)) == text
    original = formats.parse_yaml(path.read_text())
    written = formats.parse_yaml(text)
    for key in (k for k in original if k.startswith("cam")):
        for field in ("camera_model", "intrinsics", "distortion_model", "distortion_coeffs", "resolution"):
            assert_same_bits(original[key].get(field, []), written[key][field])
        if "T_cam_imu" in original[key]:
            assert_same_bits(np.array(original[key]["T_cam_imu"], dtype=float).reshape(4, 4).tolist(),
                             written[key]["T_cam_imu"])


def test_camchain_without_imu_round_trips_bit_exact():
    # A two-camera camchain.yaml: cam0 is the reference, cam1 carries only T_cn_cnm1.
    rng = np.random.default_rng(3)
    k = awkward(rng, 4)
    cams = [camera(rng, "kannala-brandt4", k, np.eye(4).tolist(), (512, 512)),
            camera(rng, "kannala-brandt4", k[::-1], random_rigid(rng), (512, 512))]
    text = kalibr.write_kalibr({"cameras": cams}, imu=False)
    assert "T_cam_imu" not in text
    back = kalibr.read_kalibr(text)
    assert_same_bits(back, {"cameras": cams})
    assert kalibr.write_kalibr(back, imu=False) == text


def test_t_cn_cnm1_written_is_the_relative_transform():
    rng = np.random.default_rng(4)
    cams = representable_cameras(rng)[:3]
    written = formats.parse_yaml(kalibr.write_kalibr({"cameras": cams}))
    for n in (1, 2):
        expected = np.array(cams[n]["imuToCamera"]) @ np.linalg.inv(cams[n - 1]["imuToCamera"])
        np.testing.assert_allclose(written[f"cam{n}"]["T_cn_cnm1"], expected, rtol=0, atol=1e-14)
    # only the stereo pair is known to overlap
    assert [written[f"cam{n}"]["cam_overlaps"] for n in range(3)] == [[1], [0], []]
    assert "T_cn_cnm1" not in written["cam0"]


@pytest.mark.parametrize("model, coefficients, index", [
    ("brown-conrady", [0.1, 0.01, 0.001, 0.002, 0.0003], 4),
    ("brown-conrady", [0.1, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-6], 13),
    ("brown-conrady", [0.1, 0.01, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0], 5),
    ("pinhole", [0.1, 0.01, 0.001], 2),
    ("omnidir", [0.1, 0.01, 0.5, 0.8, 0.0, 0.0], 2),
    ("kannala-brandt18", [0.1, 0.01, 0.0, 0.0] + [0.0] * 6 + [0.3] + [0.0] * 7, 10),
])
def test_kalibr_writer_refuses_what_kalibr_cannot_hold(model, coefficients, index):
    rng = np.random.default_rng(5)
    document = {"cameras": [camera(rng, "pinhole", []), camera(rng, model, coefficients)]}
    err = error_of(kalibr.write_kalibr, document)
    assert err.path == f"cameras[1].distortionCoefficients[{index}]"
    assert "Kalibr" in err.message


def test_writers_name_invalid_document_fields():
    rng = np.random.default_rng(6)
    good = camera(rng, "pinhole", [])
    cases = [
        ({"cameras": []}, "cameras"),
        ({"cameras": [dict(good, model="ds")]}, "cameras[0].model"),
        ({"cameras": [dict(good, imageWidth=752.0)]}, "cameras[0].imageWidth"),
        ({"cameras": [dict(good, focalLengthX="458")]}, "cameras[0].focalLengthX"),
        ({"cameras": [dict(good, focalLengthX=math.nan)]}, "cameras[0].focalLengthX"),
        ({"cameras": [dict(good, distortionCoefficients=[0.1, 0.2])]}, "cameras[0].distortionCoefficients"),
        ({"cameras": [dict(good, imuToCamera=np.eye(4)[:3].tolist())]}, "cameras[0].imuToCamera"),
        ({"cameras": [dict(good, imuToCamera=(2 * np.eye(4)).tolist())]}, "cameras[0].imuToCamera"),
    ]
    for document, path in cases:
        for write in (kalibr.write_kalibr, ros_camera_info.write_ros_camera_info):
            assert error_of(write, document).path == path
    without_extrinsics = {k: v for k, v in good.items() if k != "imuToCamera"}
    assert error_of(kalibr.write_kalibr, {"cameras": [without_extrinsics]}).path == "cameras[0].imuToCamera"


# ---- Kalibr: rejections ----------------------------------------------------------------------


def test_truncated_kalibr_files_are_refused_with_file_name(tmp_path):
    text = EUROC_MSCKF.read_text()
    cut_mid_matrix = write(tmp_path, "cut.yaml", text[: text.index("0.999557249008346") + 5])
    err = error_of(kalibr.load, cut_mid_matrix)
    assert err.file == "cut.yaml" and "not valid YAML" in err.message
    lines = TUMVI.read_text().splitlines(keepends=True)
    cut_at_line = write(tmp_path, "cut2.yaml", "".join(lines[: next(
        i for i, line in enumerate(lines) if "distortion_model" in line)]))
    err = error_of(kalibr.load, cut_at_line)
    assert (err.file, err.path, err.message) == ("cut2.yaml", "cam0.distortion_model", "missing field")
    assert str(err) == "cut2.yaml: cam0.distortion_model: missing field"


BASE_CAM = {"camera_model": "pinhole", "intrinsics": [458.654, 457.296, 367.215, 248.375],
            "distortion_model": "radtan", "distortion_coeffs": [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
            "resolution": [752, 480], "T_cam_imu": EUROC_T_CAM_IMU[0]}


@pytest.mark.parametrize("change, path, words", [
    ({"camera_model": "ds", "intrinsics": [0.1, 0.6, 1.0, 1.0, 1.0, 1.0]}, "cam0.distortion_model", "takes distortion_model none"),
    ({"camera_model": "eucm", "intrinsics": [0.6, 1.0, 1.0, 1.0, 1.0], "distortion_model": "none"}, "cam0.intrinsics", "expected 6"),
    ({"camera_model": "mei"}, "cam0.camera_model", "unknown"),
    ({"distortion_model": "fov", "distortion_coeffs": [0.9]}, "cam0.distortion_model", "no equivalent"),
    ({"distortion_model": "radtan8"}, "cam0.distortion_model", "unknown"),
    ({"camera_model": "omni", "intrinsics": [0.8, 1.0, 1.0, 1.0, 1.0], "distortion_model": "equidistant"},
     "cam0.distortion_model", "no equivalent"),
    ({"camera_model": 7}, "cam0.camera_model", "expected text"),
    ({"intrinsics": [458.654, 457.296, 367.215]}, "cam0.intrinsics", "expected 4"),
    ({"intrinsics": ["458.654", 457.296, 367.215, 248.375]}, "cam0.intrinsics[0]", "expected a number"),
    ({"intrinsics": [True, 457.296, 367.215, 248.375]}, "cam0.intrinsics[0]", "expected a number"),
    ({"intrinsics": "458.654 457.296"}, "cam0.intrinsics", "expected a list"),
    ({"distortion_coeffs": [0.1, 0.2, 0.3]}, "cam0.distortion_coeffs", "expected 4"),
    ({"resolution": [752.0, 480]}, "cam0.resolution[0]", "whole number"),
    ({"resolution": [752]}, "cam0.resolution", "[width, height]"),
    ({"resolution": None}, "cam0.resolution", "missing field"),
    ({"T_cam_imu": [[1.0, 0.0, 0.0, 0.0]] * 4}, "cam0.T_cam_imu", "row 4"),
    ({"T_cam_imu": [[2.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]},
     "cam0.T_cam_imu", "not a rotation"),
    ({"T_cam_imu": [[1.0, 0.0, 0.0]] * 3}, "cam0.T_cam_imu", "expected 4 rows"),
])
def test_kalibr_rejections_name_file_and_field(tmp_path, change, path, words):
    cam0 = {k: v for k, v in dict(BASE_CAM, **change).items() if v is not None}
    source = write(tmp_path, "chain.yaml", yaml.safe_dump({"cam0": cam0}))
    err = error_of(kalibr.load, source)
    assert (err.file, err.path) == ("chain.yaml", path)
    assert words in err.message


def test_kalibr_chain_structure_rejections():
    cam = yaml.safe_dump(BASE_CAM, default_flow_style=True).strip()
    no_imu = yaml.safe_dump({k: v for k, v in BASE_CAM.items() if k != "T_cam_imu"},
                            default_flow_style=True).strip()
    cases = [
        ("", None, "empty"),
        ("- cam0\n- cam1\n", None, "mapping"),
        ("imu0: {}\n", None, "no cameras"),
        (f"cam0: {cam}\ncam2: {cam}\n", "cam1", "gaps"),
        (f"cam0: {cam}\ncam1: {no_imu}\n", "cam1.T_cn_cnm1", "T_cam_imu or T_cn_cnm1"),
        (f"cam0: {no_imu}\ncam1: {cam}\n", "cam1.T_cam_imu", "mix frames"),
        (f"cam0: {cam}\ncam0: {cam}\n", "cam0", "duplicate key 'cam0'"),
        ("cam0: [1, 2\n", None, "not valid YAML"),
        ("cam0: 3\n", "cam0", "expected a mapping"),
    ]
    for text, path, words in cases:
        err = error_of(kalibr.read_kalibr, text, file="chain.yaml")
        assert (err.file, err.path) == ("chain.yaml", path), text
        assert words in err.message, (text, err.message)


# ---- ROS camera_info --------------------------------------------------------------------------


def test_ros_camera_info_gives_published_euroc_numbers():
    (cam,) = ros_camera_info.load(ROS_EUROC)["cameras"]
    assert (cam["imageWidth"], cam["imageHeight"]) == (752, 480)
    assert [cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"], cam["principalPointY"]] \
        == EUROC_INTRINSICS[0]
    assert cam["model"] == "brown-conrady"
    # plumb_bob's k1 k2 p1 p2 k3 (k3 = 0.) as the manual's 8, k4 k5 k6 = 0: the counts the SDK reads
    assert cam["distortionCoefficients"] == EUROC_DISTORTION[0] + [0.0] * 4
    assert cam["imuToCamera"] == np.eye(4).tolist()  # ROS has no IMU extrinsics


@pytest.mark.parametrize("model, count, ros_model", [
    ("brown-conrady", 5, "plumb_bob"), ("brown-conrady", 8, "rational_polynomial"),
    ("brown-conrady", 14, "rational_polynomial"), ("kannala-brandt4", 4, "equidistant"),
])
def test_json_ros_json_is_bit_exact(model, count, ros_model, tmp_path):
    rng = np.random.default_rng(count)
    in_file = awkward(rng, count)
    # plumb_bob's 5 are the manual's 8 with k4 k5 k6 = 0: that is what reading gives, and what
    # writes the same file as the 5 do
    coefficients = in_file + [0.0] * 3 if count == 5 else in_file
    cams = [camera(rng, "pinhole", []), camera(rng, model, coefficients, np.eye(4).tolist())]
    text = ros_camera_info.write_ros_camera_info({"cameras": cams}, 1)
    assert formats.parse_yaml(text)["distortion_model"] == ros_model
    assert_same_bits(ros_camera_info.read_ros_camera_info(text), {"cameras": [cams[1]]})
    assert ros_camera_info.write_ros_camera_info({"cameras": [dict(cams[1], distortionCoefficients=in_file)]},
                                                 camera_name="cam1") == text
    # OpenCV's FileStorage (it wants its %YAML:1.0 header) reads the same doubles.
    path = write(tmp_path, "info.yaml", "%YAML:1.0\n" + text)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    data = storage.getNode("distortion_coefficients").getNode("data")
    assert [bits(data.at(i).real()) for i in range(data.size())] == [bits(x) for x in in_file]
    k = storage.getNode("camera_matrix").getNode("data")
    assert bits(k.at(0).real()) == bits(cams[1]["focalLengthX"])
    assert bits(k.at(5).real()) == bits(cams[1]["principalPointY"])
    assert int(storage.getNode("image_width").real()) == cams[1]["imageWidth"]
    storage.release()


def test_ros_json_ros_is_identical_text():
    text = ros_camera_info.write_ros_camera_info(ros_camera_info.load(ROS_EUROC), camera_name="euroc_cam0")
    written = formats.parse_yaml(text)  # the file's own model and numbers, not the manual's 8 as rational_polynomial
    assert written["distortion_model"] == "plumb_bob"
    assert_same_bits(written["distortion_coefficients"]["data"], formats.parse_yaml(ROS_EUROC.read_text())[
        "distortion_coefficients"]["data"])
    assert ros_camera_info.write_ros_camera_info(ros_camera_info.read_ros_camera_info(text),
                                                 camera_name="euroc_cam0") == text
    assert_same_bits(ros_camera_info.read_ros_camera_info(text), ros_camera_info.load(ROS_EUROC))


def test_ros_reads_what_opencv_filestorage_writes(tmp_path):
    path = tmp_path / "cv.yaml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    k = np.array([[TUMVI_INTRINSICS[0][0], 0.0, TUMVI_INTRINSICS[0][2]],
                  [0.0, TUMVI_INTRINSICS[0][1], TUMVI_INTRINSICS[0][3]], [0.0, 0.0, 1.0]])
    storage.write("image_width", 512)
    storage.write("image_height", 512)
    storage.write("camera_name", "tumvi_cam0")
    for key, values, rows, cols in (("camera_matrix", k.ravel(), 3, 3),
                                    ("distortion_coefficients", TUMVI_DISTORTION[0], 1, 4)):
        storage.startWriteStruct(key, cv2.FILE_NODE_MAP)
        storage.write("rows", rows)
        storage.write("cols", cols)
        storage.startWriteStruct("data", cv2.FILE_NODE_SEQ | cv2.FILE_NODE_FLOW)
        for value in values:
            storage.write("", float(value))
        storage.endWriteStruct()
        storage.endWriteStruct()
        if key == "camera_matrix":
            storage.write("distortion_model", "equidistant")
    storage.release()
    (cam,) = ros_camera_info.load(path)["cameras"]
    assert cam["model"] == "kannala-brandt4"
    assert_same_bits([cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"], cam["principalPointY"]],
                     TUMVI_INTRINSICS[0])
    assert_same_bits(cam["distortionCoefficients"], TUMVI_DISTORTION[0])


def test_ros_writer_mappings_and_refusals():
    rng = np.random.default_rng(11)
    k = awkward(rng, 4)
    for cam, ros_model, coefficients in (
            (camera(rng, "pinhole", []), "plumb_bob", [0.0] * 5),
            (camera(rng, "pinhole", k[:3]), "plumb_bob", [k[0], k[1], 0.0, 0.0, k[2]]),
            (camera(rng, "brown-conrady", k), "plumb_bob", k + [0.0]),
            (camera(rng, "brown-conrady", k + [1e-3, 0.0, 0.0, 0.0]), "plumb_bob", k + [1e-3]),
            (camera(rng, "brown-conrady", k + [1e-3, 0.0, -0.0, 0.0]), "rational_polynomial", k + [1e-3, 0.0, -0.0, 0.0]),
            (camera(rng, "brown-conrady", k + [0.0, 0.0, 0.0, 2e-4]), "rational_polynomial", k + [0.0, 0.0, 0.0, 2e-4]),
            (camera(rng, "kannala-brandt18", k + [0.0] * 14), "equidistant", k)):
        written = formats.parse_yaml(ros_camera_info.write_ros_camera_info({"cameras": [cam]}))
        assert written["distortion_model"] == ros_model
        assert_same_bits(written["distortion_coefficients"]["data"], coefficients)
        assert written["projection_matrix"]["data"][:3] == [cam["focalLengthX"], 0.0, cam["principalPointX"]]
    omni = {"cameras": [camera(rng, "omnidir", [0.0, 0.0, 0.0, 0.8, 0.0, 0.0])]}
    assert error_of(ros_camera_info.write_ros_camera_info, omni).path == "cameras[0].model"
    assert error_of(ros_camera_info.write_ros_camera_info, omni, 3).path == "cameras"


@pytest.mark.parametrize("old, new, path, words", [
    ("distortion_model: plumb_bob", "distortion_model: fov", "distortion_model", "unsupported"),
    ("distortion_model: plumb_bob", "distortion_model: equidistant", "distortion_coefficients.data", "needs 4"),
    ("image_width: 752", "image_width: '752'", "image_width", "whole number"),
    ("image_height: 480\n", "", "image_height", "missing field"),
    ("  data: [458.654, 0., 367.215,", "  data: [458.654, 0.5, 367.215,", "camera_matrix.data[1]", "skew"),
    ("  cols: 5", "  cols: 4", "distortion_coefficients.data", "rows x cols"),
    ("  cols: 4\n  data: [458.654, 0., 367.215, 0., 0.,", "  cols: 3\n  data: [458.654, 0., 367.215, 0., 0.,",
     "projection_matrix.data", "rows x cols"),
    ("data: [-0.28340811,", "data: [nope,", "distortion_coefficients.data[0]", "expected a number"),
    ("0., 0., 1.]\ndistortion_model", "0., 0., 1.\ndistortion_model", None, "not valid YAML"),
])
def test_ros_rejections_name_file_and_field(tmp_path, old, new, path, words):
    text = ROS_EUROC.read_text()
    assert old in text
    source = write(tmp_path, "left.yaml", text.replace(old, new, 1))
    err = error_of(ros_camera_info.load, source)
    assert (err.file, err.path) == ("left.yaml", path)
    assert words in err.message


# ---- OpenCV stereo ----------------------------------------------------------------------------


def stereo_document(rng, model="brown-conrady", counts=(5, 8), cam0_identity=True):
    cams = [camera(rng, model, awkward(rng, counts[0]), np.eye(4).tolist() if cam0_identity else None, (752, 480)),
            camera(rng, model, awkward(rng, counts[1]), None, (752, 480))]
    return {"cameras": cams}


def test_opencv_stereo_file_gives_published_euroc_numbers():
    cam0, cam1 = opencv_stereo.load(OPENCV_EUROC)["cameras"]
    for n, cam in enumerate((cam0, cam1)):
        assert (cam["imageWidth"], cam["imageHeight"]) == (752, 480)
        assert [cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"], cam["principalPointY"]] \
            == EUROC_INTRINSICS[n]
        # D's k1 k2 p1 p2 as the manual's 8 (k3..k6 = 0): the counts the SDK reads
        assert cam["model"] == "brown-conrady" and cam["distortionCoefficients"] == EUROC_DISTORTION[n] + [0.0] * 4
    assert cam0["imuToCamera"] == np.eye(4).tolist()
    assert cam1["imuToCamera"] == EUROC_T_C1_C0


@pytest.mark.parametrize("model, counts", [("brown-conrady", (5, 8)), ("brown-conrady", (4, 14)),
                                           ("brown-conrady", (12, 8)), ("kannala-brandt4", (4, 4))])
def test_json_opencv_json_is_bit_exact_and_opencv_reads_it(model, counts, tmp_path):
    rng = np.random.default_rng(sum(counts))
    document = stereo_document(rng, model, counts)
    text = opencv_stereo.write_opencv_stereo(document)
    back = opencv_stereo.read_opencv_stereo(text)
    if model == "brown-conrady":  # 4, 5 and 12 come back in the manual's form, 8 and 14; and so go out again
        for cam in document["cameras"]:
            cam["distortionCoefficients"] += [0.0] * {4: 4, 5: 3, 12: 2}.get(len(cam["distortionCoefficients"]), 0)
        assert opencv_stereo.write_opencv_stereo(back) == opencv_stereo.write_opencv_stereo(document)
    assert_same_bits(back, document)
    path = write(tmp_path, "stereo.yaml", text)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    cam0, cam1 = document["cameras"]
    k1 = storage.getNode("K1").mat()
    assert k1.shape == (3, 3) and bits(k1[0, 0]) == bits(cam0["focalLengthX"])
    assert bits(k1[1, 2]) == bits(cam0["principalPointY"])
    assert [bits(x) for x in storage.getNode("D2").mat().ravel()] == [bits(x) for x in cam1["distortionCoefficients"]]
    relative = np.array(cam1["imuToCamera"])
    assert storage.getNode("R").mat().tobytes() == relative[:3, :3].tobytes()
    assert storage.getNode("T").mat().ravel().tobytes() == relative[:3, 3].tobytes()
    assert int(storage.getNode("width").real()) == 752 and storage.getNode("model").string() == model
    storage.release()


def test_opencv_filestorage_output_reads_bit_exact(tmp_path):
    rng = np.random.default_rng(21)
    k = [np.array([[700.0 + rng.normal(), 0.0, 640.0 + rng.normal()], [0.0, 700.0 + rng.normal(), 400.0 + rng.normal()],
                   [0.0, 0.0, 1.0]]) for _ in range(2)]
    d = [np.array([awkward(rng, 5)]), np.array(awkward(rng, 8)).reshape(8, 1)]
    relative = np.array(random_rigid(rng))
    path = tmp_path / "cv_stereo.yaml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_size", (1280, 800))  # stored as a 2x1 double !!opencv-matrix
    storage.write("K1", k[0])
    storage.write("D1", d[0])
    storage.write("M2", k[1])
    storage.write("D2", d[1])
    storage.write("R", relative[:3, :3])
    storage.write("T", relative[:3, 3:])
    storage.write("E", np.eye(3))
    storage.release()
    cam0, cam1 = opencv_stereo.load(path)["cameras"]
    for cam, kk, dd in ((cam0, k[0], d[0]), (cam1, k[1], d[1])):
        assert (cam["imageWidth"], cam["imageHeight"]) == (1280, 800)
        assert_same_bits([cam["focalLengthX"], cam["focalLengthY"], cam["principalPointX"], cam["principalPointY"]],
                         [kk[0, 0], kk[1, 1], kk[0, 2], kk[1, 2]])
        assert_same_bits(cam["distortionCoefficients"], (dd.ravel().tolist() + [0.0] * 3)[:8])  # 5 as the manual's 8
    assert_same_bits(cam1["imuToCamera"], relative.tolist())
    # ... and back out: the same R, T, K and D as OpenCV wrote.
    again = formats.parse_yaml(opencv_stereo.write_opencv_stereo({"cameras": [cam0, cam1]}))
    assert_same_bits(again["R"].fields["data"], relative[:3, :3].ravel().tolist())
    assert_same_bits(again["D2"].fields["data"], d[1].ravel().tolist())


def test_opencv_writer_uses_the_relative_pose():
    rng = np.random.default_rng(22)
    document = stereo_document(rng, cam0_identity=False)
    cam0, cam1 = opencv_stereo.read_opencv_stereo(opencv_stereo.write_opencv_stereo(document))["cameras"]
    expected = np.array(document["cameras"][1]["imuToCamera"]) @ np.linalg.inv(document["cameras"][0]["imuToCamera"])
    np.testing.assert_allclose(cam1["imuToCamera"], expected, rtol=0, atol=1e-14)
    assert cam0["imuToCamera"] == np.eye(4).tolist()


def test_opencv_models_and_options():
    rng = np.random.default_rng(23)
    fisheye = stereo_document(rng, "kannala-brandt4", (4, 4))
    text = opencv_stereo.write_opencv_stereo(fisheye).replace('model: kannala-brandt4\n', "")
    assert opencv_stereo.read_opencv_stereo(text)["cameras"][0]["model"] == "brown-conrady"
    assert_same_bits(opencv_stereo.read_opencv_stereo(text, model="kannala-brandt4"), fisheye)
    pinhole = {"cameras": [camera(rng, "pinhole", [], np.eye(4).tolist()), camera(rng, "pinhole", awkward(rng, 3))]}
    assert_same_bits(opencv_stereo.read_opencv_stereo(opencv_stereo.write_opencv_stereo(pinhole)), pinhole)
    no_size = "\n".join(line for line in OPENCV_EUROC.read_text().splitlines() if "image_size" not in line)
    assert opencv_stereo.read_opencv_stereo(no_size, image_size=(752, 480))["cameras"][1]["imageHeight"] == 480
    err = error_of(opencv_stereo.read_opencv_stereo, no_size, file="stereo.yaml")
    assert (err.file, err.path) == ("stereo.yaml", "width")
    three = {"cameras": representable_cameras(rng)[1:]}
    three["cameras"][1]["model"] = "brown-conrady"
    three["cameras"][1]["distortionCoefficients"] = awkward(rng, 5)
    pair = opencv_stereo.read_opencv_stereo(opencv_stereo.write_opencv_stereo(three, cameras=(0, 1)))
    assert len(pair["cameras"]) == 2
    assert error_of(opencv_stereo.write_opencv_stereo, three, cameras=(1, 2)).path == "cameras[2].model"
    assert error_of(opencv_stereo.write_opencv_stereo, {"cameras": three["cameras"][:1]}).path == "cameras"


@pytest.mark.parametrize("old, new, path, words", [
    ("M1: !!opencv-matrix", "X1: !!opencv-matrix", "K1", "missing field"),
    ("D2: !!opencv-matrix\n   rows: 1\n   cols: 4", "D2: !!opencv-matrix\n   rows: 2\n   cols: 2", "D2", "1 x N"),
    ("R: !!opencv-matrix\n   rows: 3\n   cols: 3", "R: !!opencv-matrix\n   rows: 1\n   cols: 9", "R", "3 x 3"),
    ("T: !!opencv-matrix", "T:", "T", "expected an !!opencv-matrix"),
    ("   data: [ 458.654, 0., 367.215,", "   data: [ 458.654, 0., 367.215, 1.,", "M1.data", "rows x cols"),
    ("   data: [ 458.654, 0.,", "   data: [ 458.654, 0.2,", "M1.data[1]", "skew"),
    ("D1: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: d", "D1: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: i",
     "D1.dt", "floating-point"),
    ("   data: [ 0.999997256477881,", "   data: [ 0.9,", "R", "not a rotation"),
    ("image_size: [ 752, 480 ]", "image_size: [ 752 ]", "image_size", "[width, height]"),
    ("image_size: [ 752, 480 ]", "image_size: [ 752, 480 ]\nM2: []", "M2", "duplicate key 'M2'"),
    ("   dt: d\n   data: [ -0.110073808127187", "   dt: d\n   data: [ -0.110073808127187,", None, "not valid YAML"),
])
def test_opencv_rejections_name_file_and_field(tmp_path, old, new, path, words):
    text = OPENCV_EUROC.read_text()
    assert old in text
    source = write(tmp_path, "stereo.yaml", text.replace(old, new, 1))
    err = error_of(opencv_stereo.load, source)
    assert (err.file, err.path) == ("stereo.yaml", path)
    assert words in err.message
    if path == "K1":
        assert error_of(opencv_stereo.read_opencv_stereo, text.replace("M1:", "K1: [1]\nM1:")).path == "M1"


# ---- the manual's form of brown-conrady ----------------------------------------------------

#: OpenCV's brown-conrady counts and the manual's form each is written in (k1 k2 p1 p2; + k3;
#: + k4 k5 k6; + s1..s4; + tauX tauY)
MANUAL_FORM = {4: 8, 5: 8, 8: 8, 12: 14, 14: 14}


@pytest.mark.parametrize("count", sorted(MANUAL_FORM))
def test_brown_conrady_in_the_manuals_form_is_the_same_lens_bit_for_bit(count):
    """4 and 5 coefficients become 8, 12 become 14, zeros added (8 and 14 stay as they are): the
    core's model and cv2.projectPoints put every ray on the same pixel, to the bit, before and after."""
    from addon.calibration import document
    from addon.lenses.camera_models import camera_model_from_json

    rng = np.random.default_rng(count)
    coefficients = [-0.28, 0.07, 2e-4, -1.8e-4, 0.01, 0.002, -0.001, 0.003, 1e-4, -2e-4, 3e-4, -1e-4, 0.01, -0.02][:count]
    coefficients = [c * (1 + 1e-3 * rng.normal()) for c in coefficients]  # doubles that need 17 digits
    padded = document.manual_coefficients("brown-conrady", coefficients)
    assert len(padded) == MANUAL_FORM[count]
    assert_same_bits(list(padded), coefficients + [0.0] * (MANUAL_FORM[count] - count))
    rays = np.c_[rng.uniform(-0.5, 0.5, (500, 2)), np.ones(500)]
    entry = camera(rng, "brown-conrady", coefficients, np.eye(4).tolist(), (752, 480))
    before, after = (camera_model_from_json(dict(entry, distortionCoefficients=list(c))).project(rays)
                     for c in (coefficients, padded))
    assert before.tobytes() == after.tobytes()
    k = np.array([[entry["focalLengthX"], 0.0, entry["principalPointX"]],
                  [0.0, entry["focalLengthY"], entry["principalPointY"]], [0.0, 0.0, 1.0]])
    opencv = [cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, np.array(c))[0].reshape(-1, 2)
              for c in (coefficients, padded)]
    assert opencv[0].tobytes() == opencv[1].tobytes()
    assert np.abs(before - opencv[0]).max() < 1e-9  # the core is OpenCV's model (tests/lenses: 1e-9 px)


def test_other_models_keep_their_coefficients_and_the_readers_write_the_manuals_form():
    from addon.calibration import document

    for model, coefficients in (("pinhole", ()), ("pinhole", (0.1, 0.01, 0.001)), ("kannala-brandt4", (0.1,) * 4),
                                ("omnidir", (0.0, 0.0, 0.0, 0.8, 0.0, 0.0)), ("eucm", (0.6, 1.1))):
        assert document.manual_coefficients(model, coefficients) == coefficients
    info = ROS_EUROC.read_text()
    for ros_model, data in (("plumb_bob", "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]"),
                            ("rational_polynomial", "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.01, "
                                                    "0.002, -0.001, 0.003, 1.0e-4, -2.0e-4, 3.0e-4, -1.0e-4]")):
        text = info.replace("distortion_model: plumb_bob", f"distortion_model: {ros_model}").replace(
            "  cols: 5\n  data: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.]",
            f"  cols: {data.count(',') + 1}\n  data: {data}")
        assert data in text
        (cam,) = ros_camera_info.read_ros_camera_info(text)["cameras"]
        read = formats.parse_yaml(text)["distortion_coefficients"]["data"]
        assert_same_bits(cam["distortionCoefficients"], read + [0.0] * (MANUAL_FORM[len(read)] - len(read)))
    stereo = OPENCV_EUROC.read_text().replace(
        "   cols: 4\n   dt: d\n   data: [ -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05 ]",
        "   cols: 12\n   dt: d\n   data: [ -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.01, 0.002, -0.001, "
        "0.003, 1.0e-4, -2.0e-4, 3.0e-4, -1.0e-4 ]")
    cam0, cam1 = opencv_stereo.read_opencv_stereo(stereo)["cameras"]
    assert len(cam0["distortionCoefficients"]) == 14 and cam0["distortionCoefficients"][12:] == [0.0, 0.0]
    assert len(cam1["distortionCoefficients"]) == 8  # D2's 4


# ---- Kalibr target --------------------------------------------------------------------------


def test_kalibr_aprilgrid_file_and_the_8_1_rule():
    grid = kalibr_target.load(APRILGRID)
    assert grid == kalibr_target.AprilGrid(tag_cols=6, tag_rows=6, tag_size=0.088, tag_spacing=0.3)
    # Manual: "measure and divide by 8.1 to get tagSize" for 6 x 6 tags, spacing 0.3.
    assert kalibr_target.aprilgrid_size_factor(6, 0.3) == pytest.approx(8.1, abs=1e-15)
    assert grid.width == pytest.approx(8.1 * 0.088, abs=1e-15)
    assert kalibr_target.aprilgrid_tag_size(8.1 * 0.037654321) == pytest.approx(0.037654321, abs=1e-15)


@pytest.mark.parametrize("cols, spacing, tag", [(6, 0.3, 0.088), (4, 0.25, 0.05), (10, 0.2, 0.0123), (3, 0.0, 1.0)])
def test_aprilgrid_tag_size_general_formula(cols, spacing, tag):
    # Edge to edge: cols tags, and a corner square of spacing * tag at each of the cols + 1 gaps.
    width = cols * tag + (cols + 1) * spacing * tag
    assert kalibr_target.aprilgrid_tag_size(width, cols, spacing) == pytest.approx(tag, rel=1e-15)
    grid = kalibr_target.AprilGrid(cols, cols + 1, tag, spacing)
    assert grid.width == pytest.approx(width, rel=1e-15)
    assert grid.height == pytest.approx((cols + 1) * tag + (cols + 2) * spacing * tag, rel=1e-15)


def test_targets_round_trip(tmp_path):
    grid = kalibr_target.AprilGrid(6, 7, 0.1 + 0.2, 1e-05 + 0.3)
    board = kalibr_target.Checkerboard(target_cols=6, target_rows=7, col_spacing=0.06, row_spacing=0.1 + 0.2)
    for target in (grid, board):
        path = tmp_path / "target.yaml"
        kalibr_target.dump(target, path)
        back = kalibr_target.load(path)
        assert back == target and bits(list(vars(back).values())[2]) == bits(list(vars(target).values())[2])
        assert yaml.safe_load(path.read_text())["target_type"] in ("aprilgrid", "checkerboard")
    text = "target_type: 'checkerboard'\ntargetCols: 8\ntargetRows: 5\nrowSpacingMeters: 0.03\ncolSpacingMeters: 0.04\n"
    assert kalibr_target.read_kalibr_target(text) == kalibr_target.Checkerboard(8, 5, 0.04, 0.03)


@pytest.mark.parametrize("text, path, words", [
    ("target_type: 'aprilgrid'\ntagCols: 2\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n", "tagCols", "at least 3"),
    ("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: true\ntagSize: 0.088\ntagSpacing: 0.3\n", "tagRows",
     "whole number"),
    ("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: -0.088\ntagSpacing: 0.3\n", "tagSize", "positive"),
    ("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 88mm\ntagSpacing: 0.3\n", "tagSize",
     "expected a number"),
    ("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\n", "tagSpacing", "missing field"),
    ("target_type: 'circlegrid'\ntargetCols: 6\n", "target_type", "unsupported"),
    ("tagCols: 6\n", "target_type", "missing field"),
    ("target_type: 'checkerboard'\ntargetCols: 6\ntargetRows: 7\nrowSpacingMeters: 0.06\n", "colSpacingMeters",
     "missing field"),
    ("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: [0.088\n", None, "not valid YAML"),
])
def test_target_rejections_name_file_and_field(tmp_path, text, path, words):
    err = error_of(kalibr_target.load, write(tmp_path, "april.yaml", text))
    assert (err.file, err.path) == ("april.yaml", path)
    assert words in err.message


def test_target_writer_and_tag_size_refuse_bad_values():
    assert error_of(kalibr_target.write_kalibr_target, kalibr_target.AprilGrid(6, 6, 0.0, 0.3)).path == "tagSize"
    assert error_of(kalibr_target.write_kalibr_target, kalibr_target.AprilGrid(6, 6, math.inf, 0.3)).path == "tagSize"
    board = kalibr_target.Checkerboard(6.0, 6, 0.1, 0.1)
    assert error_of(kalibr_target.write_kalibr_target, board).path == "targetCols"
    assert error_of(kalibr_target.aprilgrid_tag_size, 0.7, 0).path == "tagCols"
    assert error_of(kalibr_target.aprilgrid_tag_size, -0.7).path is None


# ---- shared: numbers, sources, atomic writes ------------------------------------------------------


def test_yaml_float_round_trips_through_pyyaml_and_refuses_non_finite():
    rng = np.random.default_rng(31)
    values = [0.1 + 0.2, 1e-05, 5e-324, 2.2250738585072014e-308, 1e16, 1.7976931348623157e308, -0.0, 123456789.0,
              *rng.normal(size=200).tolist(), *(10.0 ** rng.uniform(-300, 300, size=200)).tolist()]
    text = "\n".join(f"- {formats.yaml_float(v)}" for v in values)
    for reader in (yaml.safe_load, formats.parse_yaml):
        back = reader(text)
        assert all(isinstance(x, float) for x in back)
        assert [bits(x) for x in back] == [bits(x) for x in values]
    for bad in (math.nan, math.inf, -math.inf):
        assert "non-finite" in error_of(formats.yaml_float, bad, "cameras[0].focalLengthX").message
    assert formats.parse_yaml("[1e-05, 1E5, -2.5e+3, 0., .5, 7]") == [1e-05, 1e5, -2500.0, 0.0, 0.5, 7]


def test_sources_text_path_and_missing_file(tmp_path):
    text = EUROC_MSCKF.read_text()
    assert kalibr.read_kalibr(text) == kalibr.read_kalibr(str(EUROC_MSCKF)) == kalibr.load(EUROC_MSCKF)
    for missing in (tmp_path / "nowhere.yaml", str(tmp_path / "nowhere.yaml")):
        err = error_of(kalibr.load, missing)
        assert (err.file, err.message) == ("nowhere.yaml", "file not found")
    (tmp_path / "latin1.yaml").write_bytes(b"cam0: \xe9\n")
    assert error_of(kalibr.load, tmp_path / "latin1.yaml").file == "latin1.yaml"
    assert error_of(kalibr.read_kalibr, "cam0: [", file="given.yaml").file == "given.yaml"


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_atomic_dump_keeps_existing_file_when_conversion_fails(tmp_path):
    rng = np.random.default_rng(41)
    target = tmp_path / "camchain.yaml"
    target.write_text("previous content\n")
    bad = {"cameras": [camera(rng, "brown-conrady", [0.1, 0.01, 0.0, 0.0, 0.001])]}
    with pytest.raises(CalibrationError):
        kalibr.dump(bad, target)
    with pytest.raises(CalibrationError):
        opencv_stereo.dump(bad, target)
    with pytest.raises(CalibrationError):
        ros_camera_info.dump({"cameras": [camera(rng, "omnidir", [0.0, 0.0, 0.0, 0.8, 0.0, 0.0])]}, target)
    assert target.read_text() == "previous content\n" and leftovers(tmp_path) == []


def test_atomic_dump_keeps_existing_file_when_the_write_fails(tmp_path, monkeypatch):
    rng = np.random.default_rng(42)
    target = tmp_path / "camchain.yaml"
    target.write_text("previous content\n")
    os.chmod(target, 0o640)

    def broken_replace(source, destination):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(formats.common.os, "replace", broken_replace)
    with pytest.raises(CalibrationError, match="camchain.yaml: no space left on device"):  # names the output
        kalibr.dump({"cameras": representable_cameras(rng)}, target)
    assert target.read_text() == "previous content\n" and leftovers(tmp_path) == []
    monkeypatch.undo()

    document = {"cameras": representable_cameras(rng)}
    kalibr.dump(document, target)
    assert_same_bits(kalibr.load(target), document)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640 and leftovers(tmp_path) == []
    ros_camera_info.dump(document, tmp_path / "info.yaml", 2)
    assert ros_camera_info.load(tmp_path / "info.yaml")["cameras"][0]["model"] == "kannala-brandt4"


def test_formats_are_told_apart_by_parsing_not_by_the_first_character(tmp_path):
    """A camchain in YAML flow style (``{cam0: {...}}``), or in JSON's syntax, is Kalibr; a text
    that opens like JSON and is neither still gets the JSON reader's error, with line and column."""
    from addon import batch
    from addon.calibration import document

    expected = kalibr.read_kalibr(EUROC_OPENVINS)
    flow = yaml.safe_dump(formats.parse_yaml(EUROC_OPENVINS.read_text()), default_flow_style=True)
    assert flow.startswith("{cam0: {")
    as_json = yaml.safe_load(flow)
    for name, text in (("flow-camchain.yaml", flow), ("json-camchain.yaml", json.dumps(as_json))):
        (tmp_path / name).write_text(text)
        calibration, found = batch.load_any(tmp_path / name)
        assert found == "kalibr"
        assert document.same_values(calibration.to_json(), document.parse_calibration(expected).to_json())
    (tmp_path / "calibration.yaml").write_text(json.dumps(expected))
    assert batch.load_any(tmp_path / "calibration.yaml")[1] == "json"
    for name, text in (("broken.yaml", '{"cameras": [1,]}'), ("broken", '{\n "cameras": [\n  {"imageWidth": 1 "x"}]}')):
        (tmp_path / name).write_text(text)
        with pytest.raises(json.JSONDecodeError) as syntax:
            json.loads(text)
        where = f"line {syntax.value.lineno} column {syntax.value.colno}"  # Python 3.13 and 3.11 differ
        with pytest.raises(CalibrationError, match=f"^{name}: invalid JSON at {where}"):
            batch.load_any(tmp_path / name)


@pytest.mark.parametrize("old, new, path, typed", [
    ("  camera_model:", "  camera_modle:", "cam0.camera_model", "camera_modle"),
    ("  intrinsics:", "  Intrinsics:", "cam0.intrinsics", "Intrinsics"),
])
def test_kalibr_misspelled_field_is_named_with_did_you_mean(old, new, path, typed):
    text = KALIBR_WIKI.read_text().replace(old, new, 1)
    with pytest.raises(CalibrationError) as caught:
        kalibr.read_kalibr(text, file="c.yaml")
    assert caught.value.path == path
    assert caught.value.message == f"missing field (cam0 has '{typed}': did you mean '{path.split('.')[1]}'?)"


def test_ros_misspelled_field_is_named_with_did_you_mean():
    text = ROS_EUROC.read_text().replace("image_width:", "image_widht:", 1)
    with pytest.raises(CalibrationError, match=r"did you mean 'image_width'\?\)$"):
        ros_camera_info.read_ros_camera_info(text, file="c.yaml")


# --------------------------------------------------------------------------- the time shift


def _shifted(shifts) -> dict:
    from samples import example

    doc = example()
    for camera, shift in zip(doc["cameras"], shifts):
        camera["imuToCameraShiftSeconds"] = shift
    return doc


@pytest.mark.parametrize("shift", [0.01, -0.0099912345678912, 0.0, -0.0, 1e-05, 5e-324, 3.0000000000000004e-07])
def test_the_time_shift_round_trips_through_kalibr_bit_for_bit(shift):
    """calibration.json -> Kalibr -> calibration.json and Kalibr -> calibration.json -> Kalibr:
    the same double (sign of a zero included), timeshift_cam_imu the shift negated."""
    from addon.calibration import document

    doc = _shifted([shift, shift])
    text = kalibr.write_kalibr(doc)
    chain = yaml.safe_load(text)
    for n in (0, 1):
        timeshift = chain[f"cam{n}"]["timeshift_cam_imu"]
        assert isinstance(timeshift, float) and math.copysign(1.0, timeshift) == (math.copysign(1.0, -shift) if shift else math.copysign(1.0, shift))
        assert timeshift == -shift
    back = kalibr.read_kalibr(text)
    assert all(document.same_values(c["imuToCameraShiftSeconds"], float(shift)) for c in back["cameras"])
    assert kalibr.write_kalibr(back) == text  # and the Kalibr text again, character for character
    assert document.same_values(document.parse_calibration(back).to_json()["cameras"][0]["imuToCameraShiftSeconds"],
                                float(shift))


def test_a_kalibr_timeshift_is_read_negated_and_a_bad_one_named():
    wiki = kalibr.read_kalibr(DATA / "kalibr_wiki_chain.yaml")
    assert [c["imuToCameraShiftSeconds"] for c in wiki["cameras"]] == [8.121e-05, 8.681e-05]
    assert "imuToCameraShiftSeconds" not in kalibr.read_kalibr(EUROC_OPENVINS)["cameras"][0]  # none in the file: none
    bad = (DATA / "kalibr_wiki_chain.yaml").read_text().replace("timeshift_cam_imu: -8.681e-05", "timeshift_cam_imu: soon")
    with pytest.raises(CalibrationError, match=r"x.yaml: cam1.timeshift_cam_imu: expected a number"):
        kalibr.read_kalibr(bad, file="x.yaml")


def test_each_format_warns_of_what_it_cannot_hold():
    doc = _shifted([0.01, 0.02])
    doc["cameras"].append(json.loads(json.dumps(doc["cameras"][1])))
    doc["cameras"][0]["serialNumber"] = "SN-1"
    doc["deviceModel"] = "rig"
    kalibr_warnings, stereo_warnings, ros_warnings = [], [], []
    kalibr.write_kalibr(doc, warnings=kalibr_warnings)
    assert kalibr_warnings == ["imuToOutput: Kalibr camchain cannot hold it; dropped",
                               "deviceModel: Kalibr camchain cannot hold it; dropped",
                               "cameras[0].serialNumber: Kalibr camchain cannot hold it; dropped"]
    opencv_stereo.write_opencv_stereo(doc, warnings=stereo_warnings)
    assert stereo_warnings == [
        "imuToOutput: OpenCV stereo YAML cannot hold it; dropped", "deviceModel: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[0].imuToCameraShiftSeconds: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[0].serialNumber: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[1].imuToCameraShiftSeconds: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[0].imuToCamera: OpenCV stereo YAML cannot hold it (it holds cam0 -> cam1 alone, R and T); dropped",
        "cameras[2]: OpenCV stereo YAML cannot hold it (it holds two cameras); dropped"]
    ros_camera_info.write_ros_camera_info(doc, 1, warnings=ros_warnings)
    assert ros_warnings == ["imuToOutput: ROS camera_info cannot hold it; dropped",
                            "deviceModel: ROS camera_info cannot hold it; dropped",
                            "cameras[1].imuToCameraShiftSeconds: ROS camera_info cannot hold it; dropped",
                            "cameras[1].imuToCamera: ROS camera_info cannot hold it (it has no IMU); dropped"]
    camera_only = []
    kalibr.write_kalibr(doc, imu=False, warnings=camera_only)
    assert camera_only[-4:] == ["cameras[0].imuToCamera: Kalibr camchain.yaml cannot hold it (it chains camera to camera); dropped"] + [
        f"cameras[{n}].imuToCameraShiftSeconds: Kalibr camchain.yaml cannot hold it (it has no IMU); dropped" for n in range(3)]
    # a camera-referenced pair (cam0 the identity, no IMU values): OpenCV and ROS hold all of it
    pair = opencv_stereo.read_opencv_stereo(DATA / "euroc_stereo_opencv.yaml")
    quiet = []
    opencv_stereo.write_opencv_stereo(pair, warnings=quiet)
    ros_camera_info.write_ros_camera_info(pair, 0, warnings=quiet)
    assert quiet == []


def test_each_reader_warns_of_what_calibration_json_cannot_hold():
    def read(reader, source):
        warnings = []
        reader(source, warnings=warnings)
        return warnings

    assert read(kalibr.read_kalibr, EUROC_MSCKF) == ["T_imu_body: calibration.json cannot hold it; dropped"]
    assert read(kalibr.read_kalibr, EUROC_OPENVINS) == []  # rostopic and cam_overlaps as written back
    text = (DATA / "kalibr_wiki_chain.yaml").read_text().replace("/cam1/image_raw", "/right/image_raw")
    assert read(kalibr.read_kalibr, text + "  line_delay: 3.1e-05\n") == [
        "cam1.rostopic: calibration.json cannot hold it; dropped", "cam1.line_delay: calibration.json cannot hold it; dropped"]
    stereo = (DATA / "euroc_stereo_opencv.yaml").read_text()
    assert read(opencv_stereo.read_opencv_stereo, stereo) == []
    extra = stereo + "E: !!opencv-matrix\n   rows: 1\n   cols: 1\n   dt: d\n   data: [1.0]\nQ: 3\n"
    assert read(opencv_stereo.read_opencv_stereo, extra) == ["E: calibration.json cannot hold it; dropped",
                                                             "Q: calibration.json cannot hold it; dropped"]
    ros = (DATA / "euroc_cam0_camera_info.yaml").read_text()
    assert read(ros_camera_info.read_ros_camera_info, ros) == ["camera_name: calibration.json cannot hold it; dropped"]
    written = ros_camera_info.write_ros_camera_info(ros_camera_info.read_ros_camera_info(ros))
    assert read(ros_camera_info.read_ros_camera_info, written) == []  # what the writer writes, it reads quietly
    rectified = written.replace("data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]", "data: [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0]")
    assert read(ros_camera_info.read_ros_camera_info, rectified) == [
        "rectification_matrix: calibration.json cannot hold it (a rectified view); dropped"]
