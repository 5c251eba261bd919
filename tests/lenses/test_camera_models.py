"""Camera models against OpenCV (cv2.projectPoints, cv2.fisheye, cv2.omnidir) and against an
independent transcription of the manual's Kannala-Brandt equations."""

import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from addon.lenses.camera_models import camera_model_from_json, pinhole  # noqa: E402
from addon.lenses.maps import remap_table  # noqa: E402
from addon.errors import CalibrationError  # noqa: E402

W, H = 1280, 800


def camera(model, coefficients, f=700.0, cx=640.3, cy=399.7, aspect=1.001, width=W, height=H):
    entry = {
        "imageWidth": width,
        "imageHeight": height,
        "focalLengthX": f,
        "focalLengthY": f * aspect,
        "principalPointX": cx,
        "principalPointY": cy,
        "model": model,
        "imuToCamera": np.eye(4).tolist(),  # other keys are ignored
    }
    if coefficients is not None:
        entry["distortionCoefficients"] = list(coefficients)
    return camera_model_from_json(entry)


# Realistic calibrations, all invertible over the whole 1280x800 image.
STRONG_RADIAL = [-0.30, 0.11, 4e-4, -3e-4, -0.018]  # k1 about -0.3
RATIONAL_8 = [2.5, 1.3, 1e-4, -2e-4, 0.06, 2.8, 2.1, 0.35]  # large k4..k6
PRISM_12 = STRONG_RADIAL + [-0.01, 0.002, 0.0, 1e-3, -2e-4, -8e-4, 1e-4]
TILT_14 = PRISM_12 + [0.012, -0.008]
KB4_MANUAL = [-0.042199872, -0.0024873, -0.0156296, 0.008040966]  # the manual's example
KB4_190 = [0.021, 0.0042, -0.0019, 0.00021]  # 190 deg across the image diagonal with f = 430
KB18 = KB4_190 + [0.004, -0.001, 0.0002, 0.003, -0.0005, 0.0001, 0.5, -0.3, 0.2, 0.1, 0.4, 0.2, -0.3, 0.1]
OMNIDIR = [-0.25, 0.08, 0.4, 1.6, 4e-4, -2e-4]  # k1, k2, s, xi, p1, p2

ROUND_TRIP = {
    "pinhole-3": ("pinhole", [-0.30, 0.11, -0.018], 760.0),
    "brown-conrady-5": ("brown-conrady", STRONG_RADIAL, 760.0),
    "brown-conrady-8": ("brown-conrady", RATIONAL_8, 700.0),
    "brown-conrady-12": ("brown-conrady", PRISM_12, 760.0),
    "brown-conrady-14": ("brown-conrady", TILT_14, 760.0),
    "kannala-brandt4": ("kannala-brandt4", KB4_MANUAL, 689.96),
    "kannala-brandt4-190": ("kannala-brandt4", KB4_190, 430.0),
    "kannala-brandt18": ("kannala-brandt18", KB18, 430.0),
    "omnidir": ("omnidir", OMNIDIR, 1150.0),
}


def random_rays(rng, n, max_angle):
    """Unit rays uniform in solid angle within max_angle of +Z."""
    cos_t = rng.uniform(math.cos(max_angle), 1.0, n)
    phi = rng.uniform(0.0, 2 * math.pi, n)
    sin_t = np.sqrt(1.0 - cos_t**2)
    return np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)


def k_matrix(m):
    return np.array([[m.fx, m.skew, m.cx], [0.0, m.fy, m.cy], [0.0, 0.0, 1.0]])


def opencv_project(m, rays):
    """Reference projection with OpenCV's own function for the model."""
    pts = np.ascontiguousarray(rays, dtype=np.float64).reshape(-1, 1, 3)
    zero = np.zeros(3)
    c = list(m.coefficients)
    if m.model == "pinhole":
        dist = np.array([c[0], c[1], 0.0, 0.0, c[2]]) if c else np.zeros(0)
        out, _ = cv2.projectPoints(pts, zero, zero, k_matrix(m), dist)
    elif m.model == "brown-conrady":
        out, _ = cv2.projectPoints(pts, zero, zero, k_matrix(m), np.array(c))
    elif m.model == "kannala-brandt4":
        out, _ = cv2.fisheye.projectPoints(pts, zero, zero, k_matrix(m), np.array(c))
    elif m.model == "omnidir":
        k1, k2, _s, xi, p1, p2 = c
        out, _ = cv2.omnidir.projectPoints(pts, zero, zero, k_matrix(m), xi, np.array([[k1, k2, p1, p2]]))
    else:
        raise AssertionError(m.model)
    return out.reshape(-1, 2)


# ---------------------------------------------------------------------------------------------
# projection against OpenCV


BROWN_CONRADY_CASES = {
    0: ("pinhole", None),
    3: ("pinhole", [-0.30, 0.11, -0.018]),
    4: ("brown-conrady", [-0.28, 0.09, 6e-4, -4e-4]),
    5: ("brown-conrady", STRONG_RADIAL),
    8: ("brown-conrady", RATIONAL_8),
    12: ("brown-conrady", PRISM_12),
    14: ("brown-conrady", TILT_14),
}


@pytest.mark.parametrize("count", sorted(BROWN_CONRADY_CASES))
def test_project_matches_cv2_projectPoints(count):
    model, coeffs = BROWN_CONRADY_CASES[count]
    m = camera(model, coeffs, f=760.0)
    assert len(m.coefficients) == count
    rng = np.random.default_rng(count)
    rays = random_rays(rng, 20000, 0.95 * min(m.max_ray_angle, math.radians(80)))
    rays *= rng.uniform(0.1, 10.0, (len(rays), 1))  # any positive length
    ours = m.project(rays)
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours, opencv_project(m, rays), rtol=0, atol=1e-9)


def test_project_matches_cv2_fisheye():
    m = camera("kannala-brandt4", KB4_MANUAL, f=689.96)
    rays = random_rays(np.random.default_rng(1), 20000, math.radians(88))  # cv2.fisheye needs z > 0
    np.testing.assert_allclose(m.project(rays), opencv_project(m, rays), rtol=0, atol=1e-9)


def test_project_matches_cv2_omnidir_beyond_90_degrees():
    m = camera("omnidir", OMNIDIR, f=1150.0)
    assert m.max_ray_angle > math.radians(120)
    rays = random_rays(np.random.default_rng(2), 20000, 0.99 * m.max_ray_angle)
    assert (rays[:, 2] < 0).sum() > 1000
    ours = m.project(rays)
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours, opencv_project(m, rays), rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Kannala-Brandt 18


def kb18_reference(m, rays):
    """The manual's equations, transcribed literally with atan2 / cos / sin."""
    k0, k1, k2, k3, l1, l2, l3, m1, m2, m3, i1, i2, i3, i4, j1, j2, j3, j4 = m.coefficients
    x, y, z = rays[:, 0], rays[:, 1], rays[:, 2]
    theta = np.arctan2(np.hypot(x, y), z)
    phi = np.arctan2(y, x)
    r = theta + k0 * theta**3 + k1 * theta**5 + k2 * theta**7 + k3 * theta**9
    dr = (l1 * theta + l2 * theta**3 + l3 * theta**5) * (
        i1 * np.cos(phi) + i2 * np.sin(phi) + i3 * np.cos(2 * phi) + i4 * np.sin(2 * phi))
    dt = (m1 * theta + m2 * theta**3 + m3 * theta**5) * (
        j1 * np.cos(phi) + j2 * np.sin(phi) + j3 * np.cos(2 * phi) + j4 * np.sin(2 * phi))
    xp = (r + dr) * np.cos(phi) - dt * np.sin(phi)
    yp = (r + dr) * np.sin(phi) + dt * np.cos(phi)
    return np.stack([m.fx * xp + m.cx, m.fy * yp + m.cy], axis=1)


def test_kb18_with_zero_extra_terms_equals_kb4():
    kb4 = camera("kannala-brandt4", KB4_190, f=430.0)
    kb18 = camera("kannala-brandt18", KB4_190 + [0.0] * 14, f=430.0)
    rays = random_rays(np.random.default_rng(3), 20000, 0.99 * kb4.max_ray_angle)
    assert (rays[:, 2] < 0).any()
    p4, p18 = kb4.project(rays), kb18.project(rays)
    assert np.isfinite(p4).all()
    np.testing.assert_allclose(p18, p4, rtol=0, atol=1e-12)
    grid = kb4.pixel_grid()[::37]
    np.testing.assert_allclose(kb18.unproject(grid), kb4.unproject(grid), rtol=0, atol=1e-12)


def test_kb18_matches_manual_equations():
    m = camera("kannala-brandt18", KB18, f=430.0)
    rays = random_rays(np.random.default_rng(4), 20000, math.radians(110))
    ours = m.project(rays)
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours, kb18_reference(m, rays), rtol=0, atol=1e-9)


@pytest.mark.parametrize("terms, radial", [({4: 0.01, 10: 1.0}, True), ({5: 0.01, 11: 1.0}, True),
                                           ({6: 0.01, 12: 1.0}, True), ({4: 0.01, 13: 1.0}, True),
                                           ({7: 0.01, 14: 1.0}, False), ({8: 0.01, 15: 1.0}, False),
                                           ({9: 0.01, 16: 1.0}, False), ({7: 0.01, 17: 1.0}, False)])
def test_kb18_coefficient_order_is_the_sdks(terms, radial):
    """[k0..k3, l1..l3, m1..m3, i1..i4, j1..j4], as the Spectacular AI SDK 1.54.0 writes and reads
    it (its VIO's camera probed with one l or m term and one i or j term; sdk_tests/test_models.py
    checks it on calibrated files): l with i moves a point along the radius, m with j across it,
    by theta^(2n+1) times the angular term, and nothing else."""
    coefficients = KB4_190 + [0.0] * 14
    for index, value in terms.items():
        coefficients[index] = value
    full, plain = camera("kannala-brandt18", coefficients, f=430.0), camera("kannala-brandt4", KB4_190, f=430.0)
    rays = random_rays(np.random.default_rng(6), 2000, math.radians(80))
    theta, phi = np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2]), np.arctan2(rays[:, 1], rays[:, 0])
    moved = (full.project(rays) - plain.project(rays)) / [full.fx, full.fy]
    (power_index, scale), (angle_index, _) = sorted(terms.items())
    power = 2 * ((power_index - 4) % 3) + 1
    angle = (np.cos(phi), np.sin(phi), np.cos(2 * phi), np.sin(2 * phi))[(angle_index - 10) % 4]
    along, across = np.stack([np.cos(phi), np.sin(phi)], 1), np.stack([-np.sin(phi), np.cos(phi)], 1)
    radial_part, tangential_part = (moved * along).sum(1), (moved * across).sum(1)
    np.testing.assert_allclose(radial_part if radial else tangential_part, scale * theta ** power * angle,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(tangential_part if radial else radial_part, 0.0, rtol=0, atol=1e-12)
    pixels = full.project(rays)
    np.testing.assert_allclose(full.project(full.unproject(pixels)), pixels, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# unprojection


@pytest.mark.parametrize("name", sorted(ROUND_TRIP))
def test_unproject_round_trip_every_pixel(name):
    model, coeffs, f = ROUND_TRIP[name]
    m = camera(model, coeffs, f=f)
    pixels = m.pixel_grid()
    assert pixels.shape == (W * H, 2)
    rays = m.unproject(pixels)
    assert np.isfinite(rays).all(), m.describe_valid_region()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    err = np.linalg.norm(m.project(rays) - pixels, axis=1)
    assert err.max() <= 1e-6, err.max()
    assert m.is_valid_pixel(pixels, within_image=True).all()


def test_190_degree_lens_sees_behind_the_image_plane():
    m = camera("kannala-brandt4", KB4_190, f=430.0)
    corners = np.array([[0.0, 0.0], [W - 1, 0.0], [0.0, H - 1], [W - 1, H - 1]])
    rays = m.unproject(corners)
    angles = np.degrees(np.arccos(rays[:, 2]))
    assert (angles > 94).all() and m.max_ray_angle > math.radians(95)
    np.testing.assert_allclose(m.project(rays), corners, atol=1e-9)


def test_opencv_default_undistortPoints_is_off_by_pixels_on_a_strong_lens():
    m = camera("brown-conrady", STRONG_RADIAL, f=760.0)
    pixels = m.pixel_grid()
    und = cv2.undistortPoints(pixels.reshape(-1, 1, 2), k_matrix(m), np.array(STRONG_RADIAL)).reshape(-1, 2)
    cv_err = np.linalg.norm(m.project(np.c_[und, np.ones(len(und))]) - pixels, axis=1)
    ours_err = np.linalg.norm(m.project(m.unproject(pixels)) - pixels, axis=1)
    assert cv_err.max() > 1.0
    assert ours_err.max() <= 1e-6


def test_folding_rational_model_gives_nan_not_a_wrong_ray():
    # a rational radial function that turns back inside the image
    coeffs = [0.2, -0.35, 0.0, 0.0, 0.0, 0.1, 0.05, 0.0]
    m = camera("brown-conrady", coeffs, f=600.0)
    region = m.valid_region
    assert "fold-back" in region.limit
    assert 0 < region.max_ray_angle < math.radians(60)
    assert "deg" in m.describe_valid_region()

    pixels = m.pixel_grid()
    rays = m.unproject(pixels)
    ok = np.isfinite(rays[:, 0])
    assert 0.2 < ok.mean() < 0.95  # the valid part ends inside the image
    err = np.linalg.norm(m.project(rays[ok]) - pixels[ok], axis=1)
    assert err.max() <= 1e-6
    # radially symmetric: valid exactly inside the image of the fold-back radius
    xd = (pixels[:, 0] - m.cx) / m.fx
    yd = (pixels[:, 1] - m.cy) / m.fy
    rd = np.hypot(xd, yd)
    margin = 1e-9
    assert ok[rd < region.max_distorted_radius - margin].all()
    assert not ok[rd > region.max_distorted_radius + margin].any()
    np.testing.assert_array_equal(m.is_valid_pixel(pixels), ok)

    # OpenCV happily projects a ray beyond the fold-back onto a pixel that also images a ray inside
    # the valid cone: that pixel is ambiguous, so we refuse the outer ray and return the inner one
    beyond = np.array([[math.tan(region.max_ray_angle) * 1.2, 0.0, 1.0]])
    assert np.isnan(m.project(beyond)).all()
    p_cv = opencv_project(m, beyond)
    back = m.unproject(p_cv)
    assert np.isfinite(back).all()
    assert math.acos(back[0, 2]) < region.max_ray_angle
    np.testing.assert_allclose(m.project(back), p_cv, atol=1e-6)


def test_a_rational_model_limited_by_its_pole_sees_the_image_up_to_it():
    """The first root of the rational denominator bounds the valid region, and the radial
    function rises to +inf there: every distorted radius has a ray. At the root itself the
    denominator rounds to either sign; a huge negative value once made every pixel invalid
    (about half of such lenses)."""
    coeffs = [0.34, 0.26, 0.0, 0.0, 0.01, -0.1, 0.28, -0.2]
    m = camera("brown-conrady", coeffs, f=700.0)
    region = m.valid_region
    assert "pole" in region.limit and region.max_distorted_radius == math.inf
    pixels = m.pixel_grid()[::37]
    rays = m.unproject(pixels)
    assert np.isfinite(rays).all()
    assert np.linalg.norm(m.project(rays) - pixels, axis=1).max() <= 1e-6
    np.testing.assert_allclose(m.project(rays), opencv_project(m, rays), rtol=0, atol=1e-6)
    beyond = np.array([[math.tan(region.max_ray_angle) * 1.01, 0.0, 1.0]])
    assert np.isnan(m.project(beyond)).all()


@pytest.mark.parametrize("model, coefficients, index", [
    ("kannala-brandt4", KB4_MANUAL[:3] + [0.0], 3),
    ("kannala-brandt4", [4.0, 0.5656, -0.7105, 0.0], 3),
    ("brown-conrady", [0.2, -0.35, 0.0, 0.0, 0.0, 0.1, 0.05, 0.0], 7),
    ("brown-conrady", [-0.4, 0.1, 0.0, 0.0, 0.0], 4),
])
def test_a_negligible_coefficient_leaves_the_valid_region_where_it_was(model, coefficients, index):
    """1e-300 or 5e-324 for a zero is the same lens. As the leading coefficient of the fold-back
    polynomial it puts numpy's companion-matrix roots far off or beyond float64: the manual's
    kannala-brandt4 lens with a k3 of 1e-300 was valid to 180 deg with a negative distorted
    radius (no pixel had a ray), with 5e-324 it raised LinAlgError."""
    plain = camera(model, coefficients).valid_region
    for tiny in (1e-300, 5e-324):
        changed = list(coefficients)
        changed[index] = tiny
        region = camera(model, changed).valid_region
        assert region.limit == plain.limit
        assert region.max_ray_angle == pytest.approx(plain.max_ray_angle, rel=1e-12)
        assert region.max_distorted_radius == pytest.approx(plain.max_distorted_radius, rel=1e-12)


def test_the_fold_back_of_a_badly_scaled_polynomial_is_its_first_root():
    """A coefficient of 1e20 beside ones: numpy's eigenvalues of the companion matrix are off
    (2e-4 relative at 1e10, spurious or missed at 1e15); the fold-back is where the derivative
    of the radial function first reaches 0, bisected."""
    from numpy.polynomial import Polynomial

    from addon.lenses.camera_models.base import _smallest_positive_root

    for coefficients, root in [((1.0, -3e10, -3.04, 1.27, 0.009), 3.3333333333333335e-11),
                               ((1.0, -1.41, 5e15, 0.026, 9.0), math.pi ** 2),
                               ((1.0, 3e20, 0.005, -7e20, 3.09), 0.6546536707079772),
                               ((1.0, -3e30, -5.0, 5.73, -4.5), 3.333333333333333e-31)]:
        assert _smallest_positive_root(Polynomial(coefficients), math.pi ** 2) == pytest.approx(root, rel=1e-9)


HUGE = {  # coefficients up to 1e150, the document's limit, that gave overflow warnings
    "omnidir": ("omnidir", [1e150, -0.5, 1e100, 0.0996, 65536.0, 0.0]),
    "brown-conrady-tangential": ("brown-conrady", [-1e150, 3.0, 0.35, -0.166]),
    "brown-conrady-rational": ("brown-conrady", [-1e150, 65536.0, -0.439, 4e-4, -0.06, 0.027, 0.0, -1e20]),
    "brown-conrady-k1": ("brown-conrady", [1e150, 1e-300, 0.0, 0.7, -1e75, 65536.0, 5e-324, -5e-4]),
    "kannala-brandt18": ("kannala-brandt18", [8e-4, -0.48, 0.08, 1e150, -0.049, -1e150, -0.064, -5e-4, 0.5, 1e-8,
                                              1e20, 65536.0, -1e-4, -4.7e-5, 0.0, 3.6e-4, 1.0, 0.46]),
}


@pytest.mark.parametrize("name", sorted(HUGE))
def test_huge_coefficients_make_a_lens_without_a_float64_warning(name):
    """Building the lens bounds derivatives and tests the Jacobian's sign on grids: products
    beyond float64 there are infinite bounds (no point is proven by the fast path: each takes
    the careful one) or, for kannala-brandt18's Jacobian, the columns scaled to 1; never an
    overflow warning, and every ray is a unit ray or NaN."""
    import warnings

    from addon.lenses import field_of_view

    model, coefficients = HUGE[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = camera(model, coefficients, f=34.5, cx=31.3, cy=20.3, width=64, height=40)
        np.testing.assert_allclose(m.unproject([[m.cx, m.cy]]), [[0.0, 0.0, 1.0]], rtol=0, atol=1e-12)
        rays = m.unproject(m.pixel_grid())
        ok = np.isfinite(rays[:, 0])
        np.testing.assert_allclose(np.linalg.norm(rays[ok], axis=1), 1.0, rtol=0, atol=1e-12)
        _pixels, outline = field_of_view.outline(m, 64)
        assert np.isfinite(outline).all()


# ---------------------------------------------------------------------------------------------
# domain edges


ALL_MODELS = dict(ROUND_TRIP, **{"pinhole-0": ("pinhole", None, 700.0), "brown-conrady-4": ("brown-conrady", [-0.28, 0.09, 6e-4, -4e-4], 760.0)})


@pytest.mark.parametrize("name", sorted(ALL_MODELS))
def test_axis_ray_is_not_singular(name):
    model, coeffs, f = ALL_MODELS[name]
    m = camera(model, coeffs, f=f)
    p = m.project(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.5]]))
    np.testing.assert_allclose(p, [[m.cx, m.cy], [m.cx, m.cy]], rtol=0, atol=1e-12)
    r = m.unproject(np.array([[m.cx, m.cy]]))
    np.testing.assert_allclose(r, [[0.0, 0.0, 1.0]], rtol=0, atol=1e-15)
    # and just next to the axis
    tiny = np.array([[1e-12, -2e-12, 1.0]])
    back = m.unproject(m.project(tiny))
    np.testing.assert_allclose(back, tiny / np.linalg.norm(tiny), atol=1e-15)


def test_undefined_directions_project_to_nan():
    pin = camera("brown-conrady", STRONG_RADIAL, f=760.0)
    assert np.isnan(pin.project([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])).all()
    kb = camera("kannala-brandt4", KB4_190, f=430.0)
    assert np.isnan(kb.project([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])).all()
    # r(theta) = theta - 0.05 theta^5 turns back where 1 - 0.25 theta^4 = 0, at theta = sqrt(2)
    folding_kb = camera("kannala-brandt4", [0.0, -0.05, 0.0, 0.0], f=300.0)
    t = folding_kb.max_ray_angle
    assert "fold-back" in folding_kb.valid_region.limit
    assert math.isclose(t, math.sqrt(2.0), rel_tol=1e-12)
    assert np.isnan(folding_kb.project([[math.sin(t + 0.01), 0.0, math.cos(t + 0.01)]])).all()
    assert np.isfinite(folding_kb.project([[math.sin(t - 0.01), 0.0, math.cos(t - 0.01)]])).all()
    om = camera("omnidir", OMNIDIR, f=1150.0)
    t = om.max_ray_angle + 0.01
    assert np.isnan(om.project([[math.sin(t), 0.0, math.cos(t)]])).all()
    t = om.max_ray_angle - 0.01
    assert np.isfinite(om.project([[math.sin(t), 0.0, math.cos(t)]])).all()
    # far outside any image, and non-finite input
    for m in (pin, kb, om, folding_kb):
        assert np.isnan(m.unproject([[1e6, 1e6], [np.nan, 3.0], [np.inf, 0.0]])).all()
        assert np.isnan(m.project([[np.nan, 0.0, 1.0]])).all()


def test_attributes_and_shapes():
    m = camera("omnidir", OMNIDIR, f=1150.0)
    assert (m.width, m.height, m.model) == (W, H, "omnidir")
    assert (m.fx, m.cx, m.cy) == (1150.0, 640.3, 399.7)
    assert m.coefficients == tuple(OMNIDIR)
    assert m.camera_matrix[0, 1] == 0.4
    assert m.project(np.zeros((0, 3))).shape == (0, 2)
    assert m.unproject(np.zeros((5, 7, 2)) + [m.cx, m.cy]).shape == (5, 7, 3)
    assert m.project([0.0, 0.0, 1.0]).shape == (2,)
    assert m.is_valid_pixel([[m.cx, m.cy], [-5.0, 3.0]], within_image=True).tolist() == [True, False]


# ---------------------------------------------------------------------------------------------
# remap tables


def test_remap_table_matches_initUndistortRectifyMap():
    src = camera("brown-conrady", STRONG_RADIAL, f=760.0)
    rot, _ = cv2.Rodrigues(np.array([0.02, -0.03, 0.01]))
    new_k = np.array([[500.0, 0.0, 640.0], [0.0, 500.0, 400.0], [0.0, 0.0, 1.0]])
    target = pinhole(W, H, 500.0, 500.0, 640.0, 400.0)
    ours = remap_table(src, target, rot)
    assert ours.shape == (H, W, 2) and ours.dtype == np.float32
    mx, my = cv2.initUndistortRectifyMap(k_matrix(src), np.array(STRONG_RADIAL), rot, new_k, (W, H), cv2.CV_32FC1)
    np.testing.assert_allclose(ours[..., 0], mx, atol=2e-3)
    np.testing.assert_allclose(ours[..., 1], my, atol=2e-3)
    img = np.random.default_rng(5).integers(0, 255, (H, W), dtype=np.uint8)
    a = cv2.remap(img, ours, None, cv2.INTER_LINEAR)
    b = cv2.remap(img, mx, my, cv2.INTER_LINEAR)
    assert np.mean(a != b) < 0.01


def test_remap_table_matches_fisheye_map_and_marks_invalid_pixels():
    src = camera("kannala-brandt4", KB4_MANUAL, f=689.96, cx=625.77, cy=406.31)
    new_k = np.array([[400.0, 0.0, 640.0], [0.0, 400.0, 400.0], [0.0, 0.0, 1.0]])
    target = pinhole(W, H, 400.0, 400.0, 640.0, 400.0)
    ours = remap_table(src, target)
    mx, my = cv2.fisheye.initUndistortRectifyMap(k_matrix(src), np.array(KB4_MANUAL), np.eye(3), new_k, (W, H), cv2.CV_32FC1)
    np.testing.assert_allclose(ours[..., 0], mx, atol=2e-3)
    np.testing.assert_allclose(ours[..., 1], my, atol=2e-3)
    # a general target model, and rays the source cannot see get the fill value
    fold = camera("brown-conrady", [0.2, -0.35, 0.0, 0.0, 0.0, 0.1, 0.05, 0.0], f=600.0)
    table = remap_table(fold, camera("kannala-brandt4", KB4_MANUAL, f=300.0))
    assert (table == -1e5).any() and (np.abs(table) < 2000).any()


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    "model, count",
    [("pinhole", 5), ("pinhole", 1), ("brown-conrady", 3), ("brown-conrady", 6), ("brown-conrady", 0),
     ("kannala-brandt4", 5), ("kannala-brandt18", 4), ("omnidir", 4)],
)
def test_wrong_coefficient_count_raises(model, count):
    with pytest.raises(CalibrationError, match="distortionCoefficients"):
        camera(model, [0.0] * count)


def test_bad_input_raises_calibration_error():
    with pytest.raises(CalibrationError, match="unknown camera model"):
        camera("fisheye624", [0.0] * 4)
    with pytest.raises(CalibrationError, match=r"cameras\[1\]\.model"):
        camera_model_from_json({"model": "nope"}, path="cameras[1]")
    with pytest.raises(CalibrationError, match=r"distortionCoefficients\[2\]"):
        camera("kannala-brandt4", [0.0, 0.0, "x", 0.0])
    with pytest.raises(CalibrationError, match="focalLengthX"):
        camera("pinhole", None, f=-1.0)
    with pytest.raises(CalibrationError, match="imageWidth"):
        camera("pinhole", None, width=0)
    entry = {"imageWidth": W, "imageHeight": H, "focalLengthX": 1.0, "focalLengthY": 1.0, "principalPointX": 1.0, "model": "pinhole"}
    with pytest.raises(CalibrationError, match="principalPointY"):
        camera_model_from_json(entry)
    with pytest.raises(CalibrationError):
        camera_model_from_json([1, 2, 3])
