"""A camera's distortion coefficients carried to another model by what they mean (no bpy).

Each coefficient of each model is named by its meaning. Changing the model keeps the
coefficients the new model has a slot of the same meaning for, and zeroes the rest:

- ``k1``, ``k2``, ``k3``: the radial polynomial in ``r^2`` on the undistorted normalised plane,
  ``x (1 + k1 r^2 + k2 r^4 + k3 r^6)``. Brown-Conrady, the 3-coefficient pinhole and omnidir
  (``k1``, ``k2`` only; on the plane after the unit-sphere step) mean the same by them.
- ``p1``, ``p2``: tangential, the same in Brown-Conrady and omnidir.
- ``k4``..``k6``, ``s1``..``s4``, ``tx``, ``ty``: Brown-Conrady's rational, thin-prism and tilt
  terms; no other model has them.
- ``s`` (skew) and ``xi`` (the mirror parameter): omnidir's own.
- ``xi`` is also the Double Sphere's first parameter: with ``alpha = 0`` the Double Sphere
  model is omnidir with that ``xi`` and no distortion.
- ``alpha``: the unified model's ``alpha`` (denominator ``alpha d + (1 - alpha) z``), shared by
  the Double Sphere (``[xi, alpha]``, at ``xi = 0``) and EUCM (``[alpha, beta]``, at
  ``beta = 1``). EUCM's ``beta`` is neutral at 1, not 0: a missing ``beta`` becomes 1.
- ``kb_k0``..``kb_k3``: the Kannala-Brandt radial polynomial in the ray angle theta,
  ``theta (1 + k0 theta^2 + ... + k3 theta^8)``; Kannala-Brandt-4 and the first four of
  Kannala-Brandt-18. The other 14 of Kannala-Brandt-18 (``l``, ``m``, ``i``, ``j``, in the file in
  that order) are its own.

Fisheye terms never become Brown-Conrady terms, nor the other way: one is a polynomial in the
angle theta, the other in ``r = tan(theta)``, and with all coefficients zero the first model is
an equidistant fisheye and the second a pinhole, so a ``k1`` carried across would describe
neither lens. Carrying by meaning is exact where the models meet: omnidir with ``s = xi = 0``
is Brown-Conrady ``[k1, k2, p1, p2]``, and Kannala-Brandt-18 with its extra terms zero is
Kannala-Brandt-4.

The new model gets the smallest coefficient count that holds every carried non-neutral value
(a missing coefficient is zero, EUCM's beta one, so a neutral value needs no slot) among the
counts the manual writes: Brown-Conrady as 8 or 14 (``document.manual_count``), the forms the
Spectacular AI SDK reads, never OpenCV's 4, 5 or 12.
"""

from __future__ import annotations

from typing import Sequence

from ..calibration.document import MODEL_COEFFICIENT_COUNTS, manual_count
from ..errors import CalibrationError

_BROWN_CONRADY = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty")
_KANNALA_BRANDT4 = ("kb_k0", "kb_k1", "kb_k2", "kb_k3")
_KANNALA_BRANDT18 = _KANNALA_BRANDT4 + (
    "kb_l1", "kb_l2", "kb_l3", "kb_m1", "kb_m2", "kb_m3",
    "kb_i1", "kb_i2", "kb_i3", "kb_i4", "kb_j1", "kb_j2", "kb_j3", "kb_j4",
)

#: model -> the meaning of each coefficient, in the file's order, for the longest form
COEFFICIENT_MEANINGS: dict[str, tuple[str, ...]] = {
    "pinhole": ("k1", "k2", "k3"),
    "brown-conrady": _BROWN_CONRADY,
    "kannala-brandt4": _KANNALA_BRANDT4,
    "kannala-brandt18": _KANNALA_BRANDT18,
    "omnidir": ("k1", "k2", "s", "xi", "p1", "p2"),
    "doublesphere": ("xi", "alpha"),
    "eucm": ("alpha", "beta"),
}

#: the value of a coefficient that leaves the lens as it is without it (0 for all others)
NEUTRAL_VALUES: dict[str, float] = {"beta": 1.0}


def coefficient_names(model: str, count: int) -> tuple[str, ...]:
    """What each of ``count`` coefficients of ``model`` means (``kb_`` names the fisheye terms)."""
    counts = _counts(model)
    if count not in counts:
        allowed = " or ".join(str(n) for n in counts)
        raise CalibrationError(f"model {model!r} takes {allowed} coefficients, not {count}", "distortionCoefficients")
    return COEFFICIENT_MEANINGS[model][:count]


def convert_coefficients(from_model: str, coefficients: Sequence[float], to_model: str) -> tuple[float, ...]:
    """``coefficients`` of ``from_model`` as coefficients of ``to_model``, by meaning.

    Values that carry over are kept as they are (the same Python numbers, bit for bit); the
    other slots of the new model are ``0.0``.
    """
    names = coefficient_names(from_model, len(coefficients))
    _counts(to_model)
    if to_model == from_model:
        return tuple(coefficients)
    target = COEFFICIENT_MEANINGS[to_model]
    carried = {name: value for name, value in zip(names, coefficients) if name in target}
    needed = max((target.index(name) + 1 for name, value in carried.items()
                  if value != NEUTRAL_VALUES.get(name, 0.0)), default=0)
    # the fewest the manual writes: brown-conrady as 8 or 14, the forms the SDK reads
    count = manual_count(to_model, min(n for n in MODEL_COEFFICIENT_COUNTS[to_model] if n >= needed))
    return tuple(carried.get(name, NEUTRAL_VALUES.get(name, 0.0)) for name in target[:count])


def _counts(model: str) -> tuple[int, ...]:
    if model not in MODEL_COEFFICIENT_COUNTS:
        known = ", ".join(MODEL_COEFFICIENT_COUNTS)
        raise CalibrationError(f"unknown model {model!r} (known: {known})", "model")
    return MODEL_COEFFICIENT_COUNTS[model]
