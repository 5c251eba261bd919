"""The Double Sphere and EUCM models against a point-by-point transcription of the papers'
equations (Usenko, Demmel, Cremers 2018; Khomutenko, Garcia, Martinet 2016 in the Double Sphere
paper's form), against cv2.omnidir where they meet Mei's model, and their valid regions against
a scan of the lens itself."""

import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from addon.calibration import document  # noqa: E402
from addon.calibration.formats import opencv_stereo, ros_camera_info  # noqa: E402
from addon.errors import CalibrationError  # noqa: E402
from addon.lenses import field_of_view, maps  # noqa: E402
from addon.lenses.camera_models import camera_model_from_json, pinhole  # noqa: E402
from addon.lenses.model_conversion import convert_coefficients  # noqa: E402
from samples import example  # noqa: E402

W, H = 640, 400

#: (model, coefficients, fx): the calibrator's usual Double Sphere (xi < 0, alpha > 0.5), both
#: alpha branches, xi beyond 1 (the first sphere folds back), and EUCM on both branches
CASES = {
    "ds-calibrator": ("doublesphere", [-0.2114829, 0.5923458], 205.0),
    "ds-alpha-below-half": ("doublesphere", [0.31, 0.37], 190.0),
    "ds-negative-xi-alpha-0": ("doublesphere", [-0.5, 0.0], 300.0),
    "ds-xi-beyond-1": ("doublesphere", [1.4, 0.72], 420.0),
    "eucm-alpha-above-half": ("eucm", [0.6248751, 1.0431256], 260.0),
    "eucm-alpha-below-half": ("eucm", [0.31, 0.82], 250.0),
}


def camera(model, coefficients, f=250.0, cx=321.7, cy=198.4, aspect=1.003):
    return camera_model_from_json({
        "imageWidth": W, "imageHeight": H, "focalLengthX": f, "focalLengthY": f * aspect,
        "principalPointX": cx, "principalPointY": cy, "model": model, "distortionCoefficients": list(coefficients),
    }, "cameras[0]")


# --------------------------------------------------------------------------------------------
# the papers, one point at a time


def _w1(alpha):
    return alpha / (1 - alpha) if alpha <= 0.5 else (1 - alpha) / alpha


def ds_project(m, ray):
    """Usenko et al. 2018, eqs. (40)-(45)."""
    xi, alpha = m.coefficients
    x, y, z = ray
    d1 = math.sqrt(x * x + y * y + z * z)
    d2 = math.sqrt(x * x + y * y + (xi * d1 + z) ** 2)
    den = alpha * d2 + (1 - alpha) * (xi * d1 + z)
    return m.fx * x / den + m.cx, m.fy * y / den + m.cy


def ds_unproject(m, pixel):
    """Usenko et al. 2018, eqs. (46)-(51), normalised."""
    xi, alpha = m.coefficients
    mx, my = (pixel[0] - m.cx) / m.fx, (pixel[1] - m.cy) / m.fy
    r2 = mx * mx + my * my
    mz = (1 - alpha * alpha * r2) / (alpha * math.sqrt(1 - (2 * alpha - 1) * r2) + 1 - alpha)
    k = (mz * xi + math.sqrt(mz * mz + (1 - xi * xi) * r2)) / (mz * mz + r2)
    ray = np.array([k * mx, k * my, k * mz - xi])
    return ray / np.linalg.norm(ray)


def eucm_project(m, ray):
    """Khomutenko et al. 2016 as the Double Sphere paper writes it, eqs. (28)-(32)."""
    alpha, beta = m.coefficients
    x, y, z = ray
    d = math.sqrt(beta * (x * x + y * y) + z * z)
    den = alpha * d + (1 - alpha) * z
    return m.fx * x / den + m.cx, m.fy * y / den + m.cy


def eucm_unproject(m, pixel):
    """The same paper, eqs. (33)-(37), normalised."""
    alpha, beta = m.coefficients
    mx, my = (pixel[0] - m.cx) / m.fx, (pixel[1] - m.cy) / m.fy
    r2 = mx * mx + my * my
    mz = (1 - beta * alpha * alpha * r2) / (alpha * math.sqrt(1 - (2 * alpha - 1) * beta * r2) + 1 - alpha)
    ray = np.array([mx, my, mz])
    return ray / np.linalg.norm(ray)


REFERENCE = {"doublesphere": (ds_project, ds_unproject), "eucm": (eucm_project, eucm_unproject)}


def random_rays(rng, n, max_angle):
    cos_t = rng.uniform(math.cos(max_angle), 1.0, n)
    phi = rng.uniform(0.0, 2 * math.pi, n)
    sin_t = np.sqrt(1.0 - cos_t ** 2)
    return np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)


def lens_limit_deg(model, coefficients):
    """Where the lens itself ends, scanned: the first angle at which the normalised radius of
    (sin t, 0, cos t) stops growing or its denominator stops being positive."""
    theta = np.linspace(0.0, math.pi, 400001)[1:]
    x, z = np.sin(theta), np.cos(theta)
    if model == "doublesphere":
        xi, alpha = coefficients
        zs = xi + z
        den = alpha * np.hypot(x, zs) + (1 - alpha) * zs
    else:
        alpha, beta = coefficients
        den = alpha * np.sqrt(beta * x * x + z * z) + (1 - alpha) * z
    with np.errstate(all="ignore"):
        r = x / den
    bad = ~(den > 0) | (np.diff(np.concatenate([[0.0], r])) <= 0)
    return math.degrees(theta[np.argmax(bad)]) if bad.any() else 180.0


# --------------------------------------------------------------------------------------------
# projection and unprojection


@pytest.mark.parametrize("name", sorted(CASES))
def test_project_and_unproject_match_the_paper(name):
    model, coefficients, f = CASES[name]
    m = camera(model, coefficients, f=f)
    project, unproject = REFERENCE[model]
    rng = np.random.default_rng(len(name))
    rays = random_rays(rng, 3000, 0.999 * m.max_ray_angle) * rng.uniform(0.1, 10.0, (3000, 1))
    ours = m.project(rays)
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours, [project(m, r) for r in rays], rtol=1e-12, atol=1e-12 * f)
    pixels = np.column_stack([rng.uniform(-0.5, W - 0.5, 3000), rng.uniform(-0.5, H - 0.5, 3000)])
    valid = m.is_valid_pixel(pixels)
    assert valid.sum() > 1000
    np.testing.assert_allclose(m.unproject(pixels[valid]), [unproject(m, p) for p in pixels[valid]],
                               rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", sorted(CASES))
def test_round_trips_over_the_valid_region(name):
    model, coefficients, f = CASES[name]
    m = camera(model, coefficients, f=f)
    rng = np.random.default_rng(7)
    rays = random_rays(rng, 50000, m.max_ray_angle * (1 - 1e-6))  # a fold-back is ill-conditioned at its edge
    back = m.unproject(m.project(rays))
    assert np.isfinite(back).all()
    assert np.abs(back - rays).max() < 1e-11
    # every pixel of the image that has a ray projects back onto itself
    grid = m.pixel_grid()
    rays = m.unproject(grid)
    ok = np.isfinite(rays[:, 0])
    assert np.abs(np.linalg.norm(rays[ok], axis=1) - 1).max() < 1e-15
    assert np.abs(m.project(rays[ok]) - grid[ok]).max() < 1e-9


def test_double_sphere_at_alpha_0_is_mei_as_cv2_omnidir():
    """xi d1 + z in the denominator alone: Mei's unified model with that xi, no distortion;
    the paper's cone (z > -w2 d1, w2 = xi / sqrt(1 + xi^2)) is narrower than Mei's z > -xi d1."""
    m = camera("doublesphere", [0.83, 0.0], f=300.0)
    mei = camera("omnidir", [0.0, 0.0, 0.0, 0.83, 0.0, 0.0], f=300.0)
    rays = random_rays(np.random.default_rng(3), 20000, 0.999 * m.max_ray_angle)
    k = np.array([[m.fx, 0.0, m.cx], [0.0, m.fy, m.cy], [0.0, 0.0, 1.0]])
    reference, _ = cv2.omnidir.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, 0.83, np.zeros((1, 4)))
    np.testing.assert_allclose(m.project(rays), reference.reshape(-1, 2), rtol=0, atol=1e-9)
    assert math.cos(m.max_ray_angle) == pytest.approx(-0.83 / math.sqrt(1 + 0.83 ** 2), abs=1e-15)
    assert math.cos(mei.max_ray_angle) == pytest.approx(-0.83, abs=1e-15)


def test_double_sphere_at_xi_0_is_eucm_at_beta_1_and_both_at_alpha_0_a_pinhole():
    rays = random_rays(np.random.default_rng(4), 5000, math.radians(100))
    ds, eucm = camera("doublesphere", [0.0, 0.63]), camera("eucm", [0.63, 1.0])
    np.testing.assert_allclose(ds.project(rays), eucm.project(rays), rtol=1e-14, atol=1e-10)
    front = rays[rays[:, 2] > 0.2]
    plain = pinhole(W, H, 250.0, 250.0 * 1.003, 321.7, 198.4)
    for m in (camera("doublesphere", [0.0, 0.0]), camera("eucm", [0.0, 2.5])):
        np.testing.assert_allclose(m.project(front), plain.project(front), rtol=1e-14, atol=1e-10)
        assert m.max_ray_angle == pytest.approx(math.pi / 2, abs=1e-15)


# --------------------------------------------------------------------------------------------
# valid regions


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_valid_cone_ends_where_the_lens_does_or_before(name):
    """Never wider than the lens (a scan of its radius), never wider than the paper's cone,
    and equal to one of them: rays just inside project, rays just outside are NaN."""
    model, coefficients, f = CASES[name]
    m = camera(model, coefficients, f=f)
    angle = math.degrees(m.max_ray_angle)
    lens = lens_limit_deg(model, coefficients)
    if model == "doublesphere":
        xi, alpha = coefficients
        w1 = _w1(alpha)
        paper = math.degrees(math.acos(-(w1 + xi) / math.sqrt(2 * w1 * xi + xi * xi + 1)))
    else:
        alpha, beta = coefficients
        w = _w1(alpha)
        # z > -w d with d = sqrt(beta rho^2 + z^2), as an angle
        paper = math.degrees(math.atan2(1.0, -w * math.sqrt(beta / (1 - w * w))))
    assert angle <= lens + 1e-3 and angle <= paper + 1e-9
    assert min(abs(angle - lens), abs(angle - paper)) < 1e-3
    phi = np.linspace(0, 2 * math.pi, 13)
    for t, finite in ((m.max_ray_angle - 1e-7, True), (m.max_ray_angle + 1e-7, False)):
        rays = np.column_stack([math.sin(t) * np.cos(phi), math.sin(t) * np.sin(phi), np.full_like(phi, math.cos(t))])
        assert np.isfinite(m.project(rays)).all() == finite and (np.isnan(m.project(rays)).all() != finite)


def test_the_paper_cone_is_too_wide_for_negative_xi():
    """At alpha = 0, xi = -0.5 the paper's z > -w2 d1 admits rays to 63.4 deg, but the
    denominator xi d1 + z reaches 0 at 60 deg: the lens ends there, and so does the model."""
    m = camera("doublesphere", [-0.5, 0.0])
    assert math.degrees(m.max_ray_angle) == pytest.approx(60.0, abs=1e-12)
    assert "second sphere" in m.valid_region.limit
    t = math.radians(61.0)
    assert np.isnan(m.project([[math.sin(t), 0.0, math.cos(t)]])).all()


@pytest.mark.parametrize("model, coefficients, bound", [
    ("doublesphere", [0.0, 0.8], 1 / math.sqrt(2 * 0.8 - 1)),
    ("eucm", [0.8, 1.3], 1 / math.sqrt(1.3 * (2 * 0.8 - 1))),
])
def test_unprojection_ends_at_the_papers_r2_bound_when_alpha_is_above_half(model, coefficients, bound):
    m = camera(model, coefficients, f=100.0, aspect=1.0, cx=0.0, cy=0.0)
    assert m.valid_region.max_distorted_radius == pytest.approx(bound, rel=1e-12)
    inside, outside = m.unproject([[100.0 * bound * (1 - 1e-9), 0.0], [100.0 * bound * (1 + 1e-9), 0.0]])
    assert np.isfinite(inside).all() and np.isnan(outside).all()


def test_alpha_at_most_half_unprojects_the_whole_plane():
    m = camera("eucm", [0.4, 0.9])
    assert m.valid_region.max_distorted_radius == math.inf
    far = m.unproject([[1e6, -3e5]])
    assert np.isfinite(far).all() and math.degrees(math.acos(far[0, 2])) < math.degrees(m.max_ray_angle)


@pytest.mark.parametrize("model, coefficients", [
    ("doublesphere", [-0.9999999999999999, 0.5]),  # 2 w1 xi + xi^2 + 1 = (xi + 1)^2 cancels to 0
    ("eucm", [0.5, 5e-324]),  # w^2 beta + 1 - w^2 with w = 1: beta is lost beside 1
    ("eucm", [0.7, 5e-324]),  # beta (2 alpha - 1) underflows to 0: the r^2 bound is beyond float64
])
def test_the_cone_of_a_lens_at_the_edge_of_its_coefficients_ranges_is_not_a_division_by_zero(model, coefficients):
    """Each was a ZeroDivisionError (an internal error of every command that reads the lens)."""
    m = camera(model, coefficients)
    assert 0.0 < m.max_ray_angle <= math.pi
    np.testing.assert_allclose(m.unproject([[m.cx, m.cy]]), [[0.0, 0.0, 1.0]], rtol=0, atol=1e-15)
    pixels, rays = field_of_view.outline(m, 64, "cameras[0]")
    assert np.isfinite(rays).all()


def test_field_of_view_remap_and_a_rectified_view_need_nothing_model_specific():
    m = camera(*CASES["ds-calibrator"][:2], f=CASES["ds-calibrator"][2])
    pixels, rays = field_of_view.outline(m, 64, "cameras[0]")
    assert np.isfinite(rays).all() and np.abs(m.project(rays) - pixels).max() < 1e-9
    target = pinhole(320, 200, 120.0, 120.0, 159.5, 99.5)
    assert not maps.opencv_builds(m, target)
    table = maps.undistort_rectify_map(m, target)
    expected = m.project(target.unproject(target.pixel_grid())).reshape(200, 320, 2)
    assert np.abs(table - expected).max() < 1e-3


# --------------------------------------------------------------------------------------------
# coefficients, the document, other formats


@pytest.mark.parametrize("model, coefficients, index, message", [
    ("doublesphere", [-1.0, 0.5], 0, "doublesphere xi (coefficient 0) must be above -1, got -1.0"),
    ("doublesphere", [0.1, 1.2], 1, "doublesphere alpha (coefficient 1) must be in [0, 1], got 1.2"),
    ("doublesphere", [0.1, -1e-9], 1, "must be in [0, 1]"),
    ("eucm", [1.0000001, 1.0], 0, "eucm alpha (coefficient 0) must be in [0, 1]"),
    ("eucm", [0.5, 0.0], 1, "eucm beta (coefficient 1) must be positive, got 0.0"),
    ("eucm", [0.5, -2.0], 1, "must be positive"),
    ("doublesphere", [2.0 ** 53, 0.5], 0, "doublesphere xi (coefficient 0) cannot be evaluated in float64 from 2^53 "
                                          "(9.007e+15) on (xi + 1 == xi there: the ray of a pixel is lost), got 9007199254740992.0"),
    ("eucm", [0.5, 1e151], 1, "eucm coefficient 1 cannot be evaluated in float64 beyond 1e+150 in magnitude"),
])
def test_bad_coefficients_are_refused_naming_the_coefficient(model, coefficients, index, message):
    with pytest.raises(CalibrationError) as caught:
        camera(model, coefficients)
    assert caught.value.path == f"cameras[0].distortionCoefficients[{index}]"
    assert message in caught.value.message


@pytest.mark.parametrize("model, coefficients, index, message", [
    ("doublesphere", [0.1, 1.5], 1, "doublesphere alpha (coefficient 1) must be in [0, 1], got 1.5"),
    ("eucm", [0.5, 0.0], 1, "eucm beta (coefficient 1) must be positive, got 0.0"),
    ("omnidir", [0.0, 0.0, 0.0, -0.5, 0.0, 0.0], 3, "omnidir xi (coefficient 3) must be >= 0, got -0.5"),
    ("omnidir", [0.0, 0.0, 0.0, 1e16, 0.0, 0.0], 3, "omnidir xi (coefficient 3) cannot be evaluated in float64 from 2^53"),
    ("doublesphere", [2 ** 60, 0.5], 0, "doublesphere xi (coefficient 0) cannot be evaluated in float64 from 2^53"),
    ("kannala-brandt4", [0.0, -1e300, 0.0, 0.0], 1, "kannala-brandt4 coefficient 1 cannot be evaluated in float64"),
    ("kannala-brandt18", [0.0] * 17 + [1e200], 17, "kannala-brandt18 coefficient 17 cannot be evaluated in float64"),
    ("brown-conrady", [0.0] * 13 + [1e151], 13, "brown-conrady coefficient 13 cannot be evaluated in float64"),
    ("pinhole", [0.0, 0.0, -1e308], 2, "pinhole coefficient 2 cannot be evaluated in float64"),
])
def test_the_document_refuses_what_the_model_refuses(model, coefficients, index, message):
    """``validate`` and import read only the document: a file it accepts must make a lens."""
    import json
    doc = example()
    doc["cameras"][0].update(model=model, distortionCoefficients=coefficients)
    with pytest.raises(CalibrationError) as caught:
        document.loads(json.dumps(doc))
    assert caught.value.path == f"cameras[0].distortionCoefficients[{index}]"
    assert message in caught.value.message
    with pytest.raises(CalibrationError) as by_the_model:  # and every command that reads the lens, the same
        camera(model, coefficients)
    assert (by_the_model.value.path, by_the_model.value.message) == (caught.value.path, caught.value.message)


@pytest.mark.parametrize("model, coefficients", [("doublesphere", [0.1]), ("eucm", [0.5, 1.0, 0.0])])
def test_a_wrong_coefficient_count_is_refused(model, coefficients):
    with pytest.raises(CalibrationError, match="takes 2 coefficients") as caught:
        camera(model, coefficients)
    assert caught.value.path == "cameras[0].distortionCoefficients"


def test_the_document_keeps_the_calibrators_file_bit_for_bit():
    doc = example()
    doc["cameras"][0].update(model="doublesphere", distortionCoefficients=[-0.21148290000000001, 0.5923458])
    doc["cameras"][1].update(model="eucm", distortionCoefficients=[0.6248751, 1])
    import json
    calibration = document.loads(json.dumps(doc))
    assert [c.model for c in calibration.cameras] == ["doublesphere", "eucm"]
    assert document.same_values(calibration.to_json(), doc)
    assert isinstance(calibration.cameras[1].distortion_coefficients[1], int)
    bad = example()
    bad["cameras"][0].update(model="doublesphere", distortionCoefficients=[0.1, 0.5, 0.0])
    with pytest.raises(CalibrationError, match="takes 2 coefficients") as caught:
        document.loads(json.dumps(bad))
    assert caught.value.path == "cameras[0].distortionCoefficients"


def test_conversion_by_meaning():
    assert convert_coefficients("omnidir", (-0.1, 0.02, 0.0, 0.9, 0.0, 0.0), "doublesphere") == (0.9, 0.0)
    assert convert_coefficients("doublesphere", (-0.2, 0.6), "eucm") == (0.6, 1.0)  # beta is neutral at 1
    assert convert_coefficients("eucm", (0.6, 1.3), "doublesphere") == (0.0, 0.6)
    assert convert_coefficients("brown-conrady", (-0.3, 0.1, 0.0, 0.0), "eucm") == (0.0, 1.0)
    assert convert_coefficients("eucm", (0.6, 1.3), "kannala-brandt4") == (0.0,) * 4


@pytest.mark.parametrize("model, coefficients", [("doublesphere", [-0.2, 0.6]), ("eucm", [0.6, 1.04])])
def test_formats_without_these_models_refuse_them(tmp_path, model, coefficients):
    doc = example()
    doc["cameras"][1].update(model=model, distortionCoefficients=coefficients)
    with pytest.raises(CalibrationError, match=f"model '{model}'") as caught:
        ros_camera_info.dump(doc, tmp_path / "cam.yaml", camera=1)
    assert caught.value.path == "cameras[1].model"
    with pytest.raises(CalibrationError, match=f"'{model}'") as caught:
        opencv_stereo.dump(doc, tmp_path / "stereo.yaml")
    assert caught.value.path == "cameras[1].model"


def test_kalibr_ds_and_eucm_round_trip_bit_for_bit():
    """Kalibr's camchain holds both: ``camera_model: ds`` with intrinsics [xi, alpha, fu, fv,
    pu, pv], ``eucm`` with [alpha, beta, fu, fv, pu, pv], ``distortion_model: none``."""
    from addon.calibration.formats import kalibr

    doc = example()
    del doc["imuToOutput"]  # Kalibr has no field for it
    doc["cameras"][0].update(model="doublesphere", distortionCoefficients=[-0.21148290000000001, 0.5923458])
    doc["cameras"][1].update(model="eucm", distortionCoefficients=[0.6248751, 1.0431256])
    text = kalibr.write_kalibr(doc)
    assert "camera_model: ds" in text and "camera_model: eucm" in text and text.count("distortion_model: none") == 2
    cam0 = doc["cameras"][0]
    intrinsics = f"intrinsics: [{-0.21148290000000001!r}, 0.5923458, {cam0['focalLengthX']!r}"
    assert intrinsics in text
    back = kalibr.read_kalibr(text)
    for ours, theirs in zip(back["cameras"], doc["cameras"]):
        for key in ("model", "distortionCoefficients", "focalLengthX", "focalLengthY", "principalPointX",
                    "principalPointY", "imageWidth", "imageHeight"):
            assert document.same_values(ours[key], theirs[key]), key
    assert kalibr.write_kalibr(back) == text
