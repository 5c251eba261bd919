"""Changing a camera's model carries its coefficients by meaning (no Blender)."""

from __future__ import annotations

import numpy as np
import pytest

from addon.lenses.camera_models import camera_model_from_json
from addon.calibration.document import MODEL_COEFFICIENT_COUNTS
from addon.errors import CalibrationError
from addon.lenses.model_conversion import COEFFICIENT_MEANINGS, coefficient_names, convert_coefficients
from samples import COEFFICIENTS, example

KB4 = (-0.042199872, -0.0024873, -0.0156296, 0.008040966)
BC5 = (-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, -0.0123)
OMNIDIR = (-0.1, 0.02, 0.5, 0.9, 0.0003, -0.0002)
KB18 = tuple(COEFFICIENTS[("kannala-brandt18", 18)])


def _bits(values):
    return [np.float64(v).tobytes() for v in values]


def test_every_model_names_each_coefficient_once():
    for model, counts in MODEL_COEFFICIENT_COUNTS.items():
        meanings = COEFFICIENT_MEANINGS[model]
        assert len(set(meanings)) == len(meanings) == max(counts)
        for count in counts:
            assert len(coefficient_names(model, count)) == count
    assert coefficient_names("brown-conrady", 5) == ("k1", "k2", "p1", "p2", "k3")
    assert coefficient_names("kannala-brandt18", 18)[:4] == coefficient_names("kannala-brandt4", 4)


def test_kannala_brandt4_to_omnidir_carries_nothing():
    # fisheye terms (a polynomial in theta) are not omnidir's radial k1, k2 (in r), nor its skew
    # or mirror parameter: all zero, so s = 0 and xi = 0
    assert convert_coefficients("kannala-brandt4", KB4, "omnidir") == (0.0,) * 6


def test_brown_conrady_to_omnidir_keeps_k1_k2_p1_p2_in_their_slots():
    out = convert_coefficients("brown-conrady", BC5, "omnidir")
    k1, k2, p1, p2, _k3 = BC5
    assert _bits(out) == _bits((k1, k2, 0.0, 0.0, p1, p2))  # [k1, k2, s, xi, p1, p2]


def test_omnidir_to_brown_conrady_keeps_k1_k2_p1_p2():
    k1, k2, _s, _xi, p1, p2 = OMNIDIR
    out = convert_coefficients("omnidir", OMNIDIR, "brown-conrady")
    # the smallest count the manual writes that holds them: 8 (the SDK reads 8 or 14, not OpenCV's 4)
    assert _bits(out) == _bits((k1, k2, p1, p2, 0.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("count", [4, 5, 8, 12, 14])
def test_brown_conrady_to_omnidir_and_back(count):
    source = tuple(COEFFICIENTS[("brown-conrady", count)])
    back = convert_coefficients("omnidir", convert_coefficients("brown-conrady", source, "omnidir"), "brown-conrady")
    assert _bits(back) == _bits(source[:4] + (0.0,) * 4)


def test_kannala_brandt4_and_18_share_their_first_four():
    out = convert_coefficients("kannala-brandt4", KB4, "kannala-brandt18")
    assert len(out) == 18 and _bits(out[:4]) == _bits(KB4) and not any(out[4:])
    assert _bits(convert_coefficients("kannala-brandt18", KB18, "kannala-brandt4")) == _bits(KB18[:4])


def test_fisheye_and_brown_conrady_terms_do_not_mix():
    assert convert_coefficients("kannala-brandt4", KB4, "brown-conrady") == (0.0,) * 8
    assert convert_coefficients("kannala-brandt18", KB18, "pinhole") == ()
    assert convert_coefficients("brown-conrady", BC5, "kannala-brandt4") == (0.0,) * 4
    assert convert_coefficients("omnidir", OMNIDIR, "kannala-brandt18") == (0.0,) * 18


def test_pinhole_radial_terms_are_brown_conrady_k1_k2_k3():
    k1, k2, k3 = COEFFICIENTS[("pinhole", 3)]
    # k3 is Brown-Conrady's fifth coefficient; the manual writes 5 as 8
    assert _bits(convert_coefficients("pinhole", (k1, k2, k3), "brown-conrady")) == _bits((k1, k2, 0.0, 0.0, k3, 0.0, 0.0, 0.0))
    assert _bits(convert_coefficients("pinhole", (k1, k2, 0.0), "brown-conrady")) == _bits((k1, k2) + (0.0,) * 6)
    assert _bits(convert_coefficients("brown-conrady", BC5, "pinhole")) == _bits((BC5[0], BC5[1], BC5[4]))
    assert convert_coefficients("brown-conrady", (0.0, 0.0, 0.001, 0.0), "pinhole") == ()  # p1 cannot go
    assert convert_coefficients("pinhole", (), "brown-conrady") == (0.0,) * 8
    assert _bits(convert_coefficients("pinhole", (k1, k2, k3), "omnidir")) == _bits((k1, k2, 0.0, 0.0, 0.0, 0.0))


def test_smallest_count_that_holds_every_carried_value():
    """Among the counts the manual writes: Brown-Conrady as 8 or 14 (the SDK refuses OpenCV's 4,
    5 and 12); the models without such a rule take their smallest count that holds the values."""
    k8 = COEFFICIENTS[("brown-conrady", 8)]
    assert len(convert_coefficients("omnidir", OMNIDIR, "brown-conrady")) == 8
    assert len(convert_coefficients("pinhole", (0.1, 0.0, 0.0), "brown-conrady")) == 8
    assert len(convert_coefficients("pinhole", (0.1, 0.0, 0.2), "brown-conrady")) == 8
    assert len(convert_coefficients("pinhole", (0.0, 0.0, 0.0), "brown-conrady")) == 8
    assert len(convert_coefficients("brown-conrady", (0.0,) * 4, "pinhole")) == 0
    assert len(convert_coefficients("brown-conrady", (0.1, 0.0, 0.0, 0.0), "pinhole")) == 3
    assert len(convert_coefficients("brown-conrady", k8, "pinhole")) == 3
    assert len(convert_coefficients("kannala-brandt4", KB4, "brown-conrady")) == 8


def test_the_same_model_is_left_alone():
    assert _bits(convert_coefficients("brown-conrady", BC5, "brown-conrady")) == _bits(BC5)
    assert convert_coefficients("pinhole", (), "pinhole") == ()


def test_values_are_kept_exactly_ints_too():
    out = convert_coefficients("brown-conrady", (1, 0, 0, 0), "omnidir")
    assert out == (1, 0, 0.0, 0.0, 0, 0) and type(out[0]) is int


def test_bad_input_is_refused():
    with pytest.raises(CalibrationError, match="unknown model 'fisheye'"):
        convert_coefficients("brown-conrady", BC5, "fisheye")
    with pytest.raises(CalibrationError, match="takes 4 or 5 or 8 or 12 or 14 coefficients, not 3"):
        convert_coefficients("brown-conrady", BC5[:3], "omnidir")


def _camera(model, coefficients):
    camera = dict(example()["cameras"][0])
    camera.update(model=model, distortionCoefficients=list(coefficients))
    return camera_model_from_json(camera)


def test_where_the_models_meet_the_conversion_is_the_same_camera():
    rng = np.random.default_rng(3)
    rays = np.column_stack([rng.uniform(-0.6, 0.6, 500), rng.uniform(-0.4, 0.4, 500), np.ones(500)])
    # omnidir with s = xi = 0 is Brown-Conrady [k1, k2, p1, p2]
    bc4 = COEFFICIENTS[("brown-conrady", 4)]
    omnidir = _camera("omnidir", convert_coefficients("brown-conrady", bc4, "omnidir"))
    assert np.abs(omnidir.project(rays) - _camera("brown-conrady", bc4).project(rays)).max() < 1e-9
    # Kannala-Brandt-18 with its own terms zero is Kannala-Brandt-4
    kb18 = _camera("kannala-brandt18", convert_coefficients("kannala-brandt4", KB4, "kannala-brandt18"))
    assert np.abs(kb18.project(rays) - _camera("kannala-brandt4", KB4).project(rays)).max() < 1e-9
