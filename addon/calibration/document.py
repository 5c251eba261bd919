"""The ``calibration.json`` document: parse, validate and write, losslessly.

Numbers are kept as the Python values ``json`` parsed (``int`` or ``float``), never converted,
so that a document that is read and written again reproduces every value bit-for-bit. Unknown
fields, at the top level and per camera, are kept with their position in the object.
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import struct
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from ..errors import CalibrationError, did_you_mean, join_path
from .files import read_input


#: coefficient counts each model accepts: the manual's, and OpenCV's 4, 5 and 12 for brown-conrady
#: (read and written as they are; the manual writes them as 8 and 14: MANUAL_COEFFICIENT_COUNTS)
MODEL_COEFFICIENT_COUNTS: dict[str, tuple[int, ...]] = {
    "pinhole": (0, 3),
    "brown-conrady": (4, 5, 8, 12, 14),
    "kannala-brandt4": (4,),
    "kannala-brandt18": (18,),
    "omnidir": (6,),
    "doublesphere": (2,),
    "eucm": (2,),
}

#: the counts the manual writes where the project reads more (OpenCV's): the Spectacular AI
#: SDK's VIO refuses ``brown-conrady`` with 4, 5 or 12 coefficients ("must be 8 or 14"), so a
#: calibration.json made from another format gets the manual's form (:func:`manual_coefficients`)
MANUAL_COEFFICIENT_COUNTS: dict[str, tuple[int, ...]] = {
    "brown-conrady": (8, 14),
}


def manual_count(model: str, count: int) -> int:
    """How many coefficients the manual writes for ``count`` of ``model``: ``brown-conrady``'s
    4 and 5 as 8, 12 as 14; any other count as it is."""
    counts = MANUAL_COEFFICIENT_COUNTS.get(model)
    if counts is None or count in counts:
        return count
    return min(n for n in counts if n > count)


def manual_coefficients(model: str, coefficients: Sequence) -> tuple:
    """``coefficients`` of ``model`` in the manual's form: ``brown-conrady``'s OpenCV counts 4
    (k1, k2, p1, p2) and 5 (+ k3) as 8 (+ k4, k5, k6), 12 (+ s1..s4) as 14 (+ tauX, tauY), the
    added terms 0.0: OpenCV's model (and the project's) with them zero is the same lens, every
    projected pixel the same bits. Any other count or model: ``coefficients`` as they are."""
    coefficients = tuple(coefficients)
    return coefficients + (0.0,) * (manual_count(model, len(coefficients)) - len(coefficients))


def not_in_manual_form(calibration: "Calibration") -> list[tuple[int, int]]:
    """``(camera index, coefficient count)`` of each camera whose coefficients are not in the
    manual's form (``brown-conrady`` with 4, 5 or 12), which the SDK's VIO refuses."""
    return [(index, len(camera.distortion_coefficients)) for index, camera in enumerate(calibration.cameras)
            if manual_count(camera.model, len(camera.distortion_coefficients)) != len(camera.distortion_coefficients)]


#: the coefficients the manual's form adds to brown-conrady's 4, 5 and 12
_ADDED_TERMS = {4: "k3..k6", 5: "k4, k5, k6", 12: "tauX, tauY"}


def manual_form_warnings(calibration: "Calibration", name: str | None = None, written: bool = False) -> list[str]:
    """A warning for each camera whose coefficients the Spectacular AI SDK does not read
    (``brown-conrady`` with OpenCV's 4, 5 or 12: its VIO refuses them, "must be 8 or 14"), with
    the command that writes the file in the manual's form (``name``: the file's). The file itself
    is read, kept and exported as it is. ``written``: the line for a copy made in that form
    (:func:`in_manual_form`, what ``convert`` writes) instead."""
    lines = []
    for index, count in not_in_manual_form(calibration):
        path = f"cameras[{index}].distortionCoefficients"
        form = f"{manual_count('brown-conrady', count)} ({_ADDED_TERMS[count]} = 0"
        if written:
            lines.append(f"{path}: brown-conrady with {count} coefficients written with {form}: the same lens), the "
                         "manual's form, which the Spectacular AI SDK reads")
        else:
            command = f"convert {shlex.quote(name) if name else 'FILE'} OUT.json"
            lines.append(f"{path}: brown-conrady with {count} coefficients: the Spectacular AI SDK reads 8 or 14 (the "
                         f"manual's forms) and refuses this file; {command} writes the same lens with {form})")
    return lines


def in_manual_form(calibration: "Calibration") -> "Calibration":
    """``calibration`` with every camera's coefficients in the manual's form
    (:func:`manual_coefficients`): the same lenses, every other value and field as it is."""
    short = {index for index, _count in not_in_manual_form(calibration)}
    if not short:
        return calibration
    cameras = [camera.with_changes(distortion_coefficients=manual_coefficients(camera.model,
                                                                               camera.distortion_coefficients))
               if index in short else camera for index, camera in enumerate(calibration.cameras)]
    return calibration.with_changes(cameras=cameras)


#: from 2^53 on float64 has xi + 1 == xi: the lift of a pixel to the unit sphere of omnidir and
#: doublesphere, a difference of numbers near xi (lambda - xi), loses the ray (the axis's is 0)
_XI_MAX = 2.0 ** 53
_XI_FLOAT64 = "cannot be evaluated in float64 from 2^53 (9.007e+15) on (xi + 1 == xi there: the ray of a pixel is lost)"

#: the coefficients whose values a model restricts: (index, name, rule, test). Outside them the
#: model has no meaning (Mei's xi < 0; the unified papers' alpha outside [0, 1], beta <= 0, and a
#: Double Sphere xi <= -1, where the paraxial focal length fx / (1 + xi) is infinite) or cannot
#: be evaluated in float64 (xi from 2^53 on).
MODEL_COEFFICIENT_RANGES: dict[str, tuple[tuple[int, str, str, Any], ...]] = {
    "omnidir": ((3, "xi", "must be >= 0", lambda v: v >= 0.0),
                (3, "xi", _XI_FLOAT64, lambda v: v < _XI_MAX)),
    "doublesphere": ((0, "xi", "must be above -1", lambda v: v > -1.0),
                     (0, "xi", _XI_FLOAT64, lambda v: v < _XI_MAX),
                     (1, "alpha", "must be in [0, 1]", lambda v: 0.0 <= v <= 1.0)),
    "eucm": ((0, "alpha", "must be in [0, 1]", lambda v: 0.0 <= v <= 1.0),
             (1, "beta", "must be positive", lambda v: v > 0.0)),
}


#: the largest distortion coefficient (in magnitude) the camera models evaluate in float64: they
#: multiply coefficients in pairs (the fold-back polynomial of a rational Brown-Conrady lens,
#: kannala-brandt18's l i and m j terms, xi^2 of omnidir and doublesphere), and 1e150^2 leaves
#: float64 (up to 1.8e308) room for the factors and powers of the radius beside them
MAX_DISTORTION_COEFFICIENT = 1e150


def check_coefficient_ranges(model: str, coefficients, path: str) -> None:
    """CalibrationError at ``path[i]`` for a coefficient outside the range its model allows, or
    beyond what its model evaluates in float64 (``MAX_DISTORTION_COEFFICIENT``)."""
    for index, name, rule, test in MODEL_COEFFICIENT_RANGES.get(model, ()):
        value = coefficients[index]
        if not test(value):
            raise CalibrationError(f"{model} {name} (coefficient {index}) {rule}, got {value!r}",
                                   path=join_path(path, index))
    for index, value in enumerate(coefficients):
        if not abs(value) <= MAX_DISTORTION_COEFFICIENT:
            raise CalibrationError(f"{model} coefficient {index} cannot be evaluated in float64 beyond "
                                   f"{MAX_DISTORTION_COEFFICIENT:g} in magnitude (the camera models multiply "
                                   f"coefficients in pairs), got {value!r}", path=join_path(path, index))


#: the camera fields of the manual, in the order a new file writes them
CAMERA_FIELDS = (
    "imageWidth",
    "imageHeight",
    "focalLengthX",
    "focalLengthY",
    "principalPointX",
    "principalPointY",
    "model",
    "distortionCoefficients",
    "imuToCamera",
    "imuToCameraShiftSeconds",
)


#: the optional camera fields (a camera without them is complete)
OPTIONAL_CAMERA_FIELDS = ("imuToCameraShiftSeconds",)


TOP_LEVEL_FIELDS = ("cameras", "imuToOutput")


#: how far a rotation may be from orthonormal before it is rejected
ROTATION_TOLERANCE = 1e-3


Matrix4 = tuple[tuple[Any, Any, Any, Any], ...]


IDENTITY4: Matrix4 = tuple(tuple(1.0 if i == j else 0.0 for j in range(4)) for i in range(4))


# --------------------------------------------------------------------------------------------
# the model


@dataclass(frozen=True)
class Camera:
    """One entry of ``cameras[]``, values exactly as read (``int`` or ``float``).

    ``image_width``, ``image_height`` (pixels), ``focal_length_x``, ``focal_length_y``,
    ``principal_point_x``, ``principal_point_y`` (pixels, OpenCV: the centre of pixel (0, 0) at
    (0, 0)), ``model`` and ``distortion_coefficients`` (a tuple, in the manual's order),
    ``imu_to_camera`` (the 4x4 ``imuToCamera`` as a tuple of rows; ``imu_to_camera_matrix``
    gives it as a float64 array), ``imu_to_camera_shift_seconds`` (None when absent), ``extra``
    (unknown fields, kept). ``with_changes(**fields)`` is a validated copy; ``to_json()`` the
    entry as a dict.
    """

    image_width: int
    image_height: int
    focal_length_x: float
    focal_length_y: float
    principal_point_x: float
    principal_point_y: float
    model: str
    distortion_coefficients: tuple[float, ...]
    imu_to_camera: Matrix4
    #: unknown fields, kept for the round trip
    extra: dict[str, Any] = field(default_factory=dict)
    #: the field order of the source object (known and unknown names)
    key_order: tuple[str, ...] = ()
    #: ``False`` when the source had no ``distortionCoefficients`` field (a bare pinhole)
    has_coefficient_field: bool = True
    #: ``imuToCameraShiftSeconds`` (optional; None when absent): the SDK's camera-IMU time
    #: offset, t_imu = t_camera - shift (a frame stamped t shows the scene at IMU time t - shift)
    imu_to_camera_shift_seconds: float | None = None

    @property
    def imu_to_camera_matrix(self) -> np.ndarray:
        return np.array(self.imu_to_camera, dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        values = {
            "imageWidth": self.image_width,
            "imageHeight": self.image_height,
            "focalLengthX": self.focal_length_x,
            "focalLengthY": self.focal_length_y,
            "principalPointX": self.principal_point_x,
            "principalPointY": self.principal_point_y,
            "model": self.model,
            "imuToCamera": [list(row) for row in self.imu_to_camera],
        }
        if self.has_coefficient_field or self.distortion_coefficients:
            values["distortionCoefficients"] = list(self.distortion_coefficients)
        if self.imu_to_camera_shift_seconds is not None:
            values["imuToCameraShiftSeconds"] = self.imu_to_camera_shift_seconds
        return _ordered(values, self.extra, self.key_order, CAMERA_FIELDS)

    def with_changes(self, **changes) -> "Camera":
        """A copy with fields replaced; the result is validated like a parsed camera."""
        if "imu_to_camera" in changes:
            changes["imu_to_camera"] = matrix_to_tuple(changes["imu_to_camera"])
        if "distortion_coefficients" in changes:
            changes["distortion_coefficients"] = tuple(changes["distortion_coefficients"])
            changes.setdefault("has_coefficient_field", True)
        camera = replace(self, **changes)
        return parse_camera(camera.to_json(), "camera")


@dataclass(frozen=True)
class Calibration:
    """A whole ``calibration.json``: ``cameras`` (a tuple of :class:`Camera`), ``imu_to_output``
    (the 4x4 ``imuToOutput`` as a tuple of rows, None when absent; ``imu_to_output_matrix`` as
    a float64 array) and ``extra`` (unknown top-level fields, kept). Frozen:
    ``with_changes(cameras=..., imu_to_output=...)`` is a validated copy; ``to_json()`` the
    document as a dict, in the source's field order.
    """

    cameras: tuple[Camera, ...]
    imu_to_output: Matrix4 | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    key_order: tuple[str, ...] = ()

    @property
    def imu_to_output_matrix(self) -> np.ndarray | None:
        if self.imu_to_output is None:
            return None
        return np.array(self.imu_to_output, dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        values: dict[str, Any] = {"cameras": [c.to_json() for c in self.cameras]}
        if self.imu_to_output is not None:
            values["imuToOutput"] = [list(row) for row in self.imu_to_output]
        return _ordered(values, self.extra, self.key_order, TOP_LEVEL_FIELDS)

    def with_changes(self, **changes) -> "Calibration":
        if changes.get("imu_to_output") is not None:
            changes["imu_to_output"] = matrix_to_tuple(changes["imu_to_output"])
        if "cameras" in changes:
            changes["cameras"] = tuple(changes["cameras"])
        calibration = replace(self, **changes)
        return parse_calibration(calibration.to_json())


def _ordered(values: dict, extra: dict, key_order: Sequence[str], canonical: Sequence[str]) -> dict:
    """Known ``values`` and ``extra`` fields in the source order; new fields after, canonically."""
    merged = {**extra, **values}
    order = [key for key in key_order if key in merged]
    placed = set(order)
    missing = [key for key in canonical if key in merged and key not in placed]
    if missing:  # a few known fields at most: place each after its closest earlier canonical field
        for key in missing:
            position = canonical.index(key)
            before = [k for k in canonical[:position] if k in placed]
            order.insert(order.index(before[-1]) + 1 if before else 0, key)
            placed.add(key)
    order += [key for key in extra if key not in placed]
    return {key: merged[key] for key in order}


def matrix_to_tuple(matrix) -> Matrix4:
    """A 4x4 array or nested list as a tuple of tuples of Python numbers (float64 kept exact)."""
    rows = np.asarray(matrix).tolist() if isinstance(matrix, np.ndarray) else matrix
    return tuple(tuple(_python_number(v) for v in row) for row in rows)


def _python_number(value):
    if isinstance(value, (bool, np.bool_)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


# --------------------------------------------------------------------------------------------
# reading


#: a calibration needs 4 levels; deeper nesting is refused (and cannot exhaust the stack)
MAX_DEPTH = 64


#: a whole number with more digits is far beyond any double (10**309 already overflows)
MAX_INTEGER_DIGITS = 400


#: Blender's render resolution holds 4 to 65536 pixels a side (and so does every remap table here)
MAX_IMAGE_SIZE = 65536


class _Unreadable:
    """What the JSON parser found where no value can be kept (a NaN, a huge number, an object
    with a key twice); refused, with its JSON path, once the whole tree is read."""

    __slots__ = ("reason",)
    #: how many were ever made: a parse that made none needs no search for them
    made = 0

    def __init__(self, reason: str):
        self.reason = reason
        _Unreadable.made += 1


def _parse_constant(name: str):
    return _Unreadable(f"{name} is not a JSON number (values must be finite numbers)")


def parse_json_int(text: str):
    """How this module reads a JSON whole number: an ``int``, ``-0`` as the double -0.0 (so its
    sign survives), and a number too long for any double as a value refused later."""
    return _parse_int(text)


def _parse_int(text: str):
    digits = len(text) - text.startswith("-")
    if digits > MAX_INTEGER_DIGITS:
        return _Unreadable(f"a whole number of {digits} digits is beyond the range of a double")
    if digits > 308 and int(text).bit_length() > 1024:
        return _Unreadable("a whole number beyond the range of a double")
    # "-0" is a negative zero as a double; keep its sign
    return -0.0 if text == "-0" else int(text)


def _parse_float(text: str):
    value = float(text)
    if not math.isfinite(value):
        return _Unreadable(f"{text[:40]} is beyond the range of a double")
    return value


def _pairs_without_duplicates(pairs):
    out = dict(pairs)
    if len(out) == len(pairs):
        return out
    seen = set()
    for key, _value in pairs:
        if key in seen:
            return _Unreadable(f"field {key!r} appears twice in this object")
        seen.add(key)
    return out


#: what in a JSON text may need the number hooks above (a NaN, -0, a number too long or too big
#: for a double): a text without any is parsed by ``json``'s C scanner alone, ten times faster.
#: A match inside a string only costs the slower parse. Separate searches: one alternation of
#: them all takes twice as long as the five.
_NEEDS_NUMBER_HOOKS = (re.compile(r"-0(?![.\deE])"), re.compile(r"[eE][-+]?[0-9]{3}"), re.compile(r"[0-9]{210}"))


def _parse_json(text: str):
    """The JSON value of ``text``, as the hooks above read it."""
    if "NaN" not in text and "Infinity" not in text and not any(p.search(text) for p in _NEEDS_NUMBER_HOOKS):
        return json.loads(text, object_pairs_hook=_pairs_without_duplicates)
    return json.loads(text, parse_constant=_parse_constant, parse_int=_parse_int, parse_float=_parse_float,
                      object_pairs_hook=_pairs_without_duplicates)


def refuse_unwritable(data: Any, file: str | None = None) -> None:
    """Raise ``CalibrationError`` (with the JSON path) for the first value in a parsed tree that
    could not be written back: what the parser marked, nesting deeper than ``MAX_DEPTH``, a
    string with a lone surrogate (not UTF-8), a number that is not finite or has too many
    digits, a value of a type JSON has no word for. Iterative, linear in the tree's size; the
    JSON path of a value is only spelled out for the one refused."""
    problem = _value_problem(data)
    if problem is not None:
        raise CalibrationError(problem, None, file)
    if type(data) not in (dict, list):
        return
    stack = [(data, (), 0)]  # a container, where it is (the keys from the root), its depth
    while stack:
        value, where, depth = stack.pop()
        if depth >= MAX_DEPTH:
            raise CalibrationError(f"nested more than {MAX_DEPTH} levels deep", _spelled(where), file)
        if type(value) is dict:
            for key in value:
                if type(key) is not str:
                    raise CalibrationError(f"field name {key!r} is not text", _spelled(where), file)
                if not key.isascii() and _lone_surrogate(key):
                    raise CalibrationError(_lone_surrogate(key), _spelled(where), file)
            members = value.items()
        else:
            members = enumerate(value)
        for key, item in members:
            kind = type(item)
            if kind is dict or kind is list:
                stack.append((item, (*where, key), depth + 1))
            elif kind is not float or not math.isfinite(item):  # finite floats: most values, fine
                problem = _value_problem(item)
                if problem is not None:
                    raise CalibrationError(problem, _spelled((*where, key)), file)


def _value_problem(value: Any) -> str | None:
    """Why one value (a container's members aside) cannot be written as JSON, or None."""
    kind = type(value)
    if kind is str:
        return None if value.isascii() else _lone_surrogate(value)
    if kind is float:
        return None if math.isfinite(value) else f"must be finite, not {value!r}"
    if kind is int:  # a longer one cannot be a double (and its digits may not print)
        return None if value.bit_length() <= 1024 else "a whole number beyond the range of a double"
    if kind is bool or value is None or kind is dict or kind is list:
        return None
    if kind is _Unreadable:
        return value.reason
    return f"{kind.__name__} is not a JSON value"


def _spelled(where: tuple) -> str:
    """The JSON path (``cameras[0].model``) of the keys ``where`` leads through from the root."""
    path = ""
    for key in where:
        path = join_path(path, key)
    return path


def _lone_surrogate(text: str) -> str | None:
    """Why ``text`` cannot be written as UTF-8 (a lone surrogate), or None."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as err:
        return f"a lone surrogate \\u{ord(text[err.start]):04x} is not a character (not writable as UTF-8)"
    return None


def _deepest_nesting(text: str) -> tuple[int, int]:
    """How deep the brackets of a JSON text nest outside strings, and the character index where
    they first nest deeper than ``MAX_DEPTH`` (-1 if they never do). Vectorised: a 16 MiB text
    takes milliseconds, where a loop over its characters took seconds."""
    # an escaped backslash or quote cannot open or close a string: blank both, same length
    bare = text.replace("\\\\", "  ").replace('\\"', "  ").encode("utf-8", "surrogatepass")
    codes = np.frombuffer(bare, dtype=np.uint8)  # brackets and quotes are single bytes in UTF-8
    outside = (np.cumsum(codes == ord('"'), dtype=np.int64) & 1) == 0
    opens = ((codes == ord("[")) | (codes == ord("{"))) & outside
    where = np.flatnonzero(opens | (((codes == ord("]")) | (codes == ord("}"))) & outside))
    if not len(where):
        return 0, -1
    depth = np.cumsum(np.where(opens[where], 1, -1), dtype=np.int64)
    deepest = int(depth.max())
    if deepest <= MAX_DEPTH:
        return deepest, -1
    byte = int(where[int(np.argmax(depth > MAX_DEPTH))])
    return deepest, len(bare[:byte].decode("utf-8", "surrogatepass"))


def _nesting_error(text: str, index: int, file: str | None) -> CalibrationError:
    line = text.count("\n", 0, index) + 1
    column = index - (text.rfind("\n", 0, index) + 1) + 1
    return CalibrationError(f"nested more than {MAX_DEPTH} levels deep (line {line} column {column})", file=file)


#: a JSON escape of a surrogate (paired ones are joined by the parser; lone ones are refused)
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")


def _surely_writable(text: str, unreadable_before: int, from_bytes: bool) -> bool:
    """Whether a JSON text the parser has just read (``refuse_unwritable`` need not walk it):
    the parser made no ``_Unreadable``, the text escapes no surrogate and holds none (text
    decoded from UTF-8 holds none), and its brackets nest at most ``MAX_DEPTH`` deep. Finite
    numbers, text keys and JSON types the parser gives anyway."""
    if _Unreadable.made != unreadable_before or _SURROGATE_ESCAPE.search(text):
        return False
    if not from_bytes and not text.isascii() and _lone_surrogate(text):
        return False
    return text.count("[") + text.count("{") <= MAX_DEPTH or _deepest_nesting(text)[0] <= MAX_DEPTH


def loads(text: str | bytes, file: str | None = None) -> Calibration:
    """Parse and validate the text of a ``calibration.json``."""
    from_bytes = isinstance(text, bytes)
    if from_bytes:
        try:
            text = text.decode("utf-8-sig")
        except UnicodeDecodeError as err:
            raise CalibrationError(f"not UTF-8 text ({err.reason} at byte {err.start})", file=file) from None
    elif text.startswith("\ufeff"):
        text = text[1:]
    unreadable_before = _Unreadable.made
    try:
        data = _parse_json(text)
    except json.JSONDecodeError as err:
        raise CalibrationError(
            f"invalid JSON at line {err.lineno} column {err.colno}: {err.msg}", file=file
        ) from None
    except RecursionError:
        raise _nesting_error(text, max(_deepest_nesting(text)[1], 0), file) from None
    except ValueError as err:
        raise CalibrationError(f"invalid JSON: {err}", file=file) from None
    try:
        if _surely_writable(text, unreadable_before, from_bytes):
            return _checked_calibration(data)
        return parse_calibration(data)
    except CalibrationError as err:
        raise err.with_file(file) if file else err from None


def load(path: str | os.PathLike) -> Calibration:
    """Read and validate a ``calibration.json``; errors name the file (its base name)."""
    return loads(read_input(path), file=os.path.basename(os.fspath(path)))


def parse_calibration(data: Any) -> Calibration:
    """Validate a parsed JSON value as a calibration document."""
    refuse_unwritable(data)
    return _checked_calibration(data)


def _checked_calibration(data: Any) -> Calibration:
    """``parse_calibration`` of a tree already known to be writable (``refuse_unwritable``)."""
    if not isinstance(data, dict):
        raise CalibrationError(f"the document must be a JSON object, not {_kind(data)}")
    if "cameras" not in data:
        raise CalibrationError("missing field" + did_you_mean("cameras", data, None, TOP_LEVEL_FIELDS), path="cameras")
    cameras_value = data["cameras"]
    if not isinstance(cameras_value, list):
        raise CalibrationError(f"must be a list of cameras, not {_kind(cameras_value)}", path="cameras")
    if not cameras_value:
        raise CalibrationError("must list at least one camera", path="cameras")
    cameras = tuple(parse_camera(c, join_path("cameras", i)) for i, c in enumerate(cameras_value))
    imu_to_output = None
    if "imuToOutput" in data:
        imu_to_output = parse_rigid_matrix(data["imuToOutput"], "imuToOutput")
    extra = {k: v for k, v in data.items() if k not in TOP_LEVEL_FIELDS}
    return Calibration(cameras, imu_to_output, extra, tuple(data))


def parse_camera(data: Any, path: str) -> Camera:
    if not isinstance(data, dict):
        raise CalibrationError(f"must be a JSON object, not {_kind(data)}", path=path)

    def need(key):
        if key not in data:
            raise CalibrationError("missing field" + did_you_mean(key, data, path, CAMERA_FIELDS), path=join_path(path, key))
        return data[key]

    width = _image_size(need("imageWidth"), join_path(path, "imageWidth"))
    height = _image_size(need("imageHeight"), join_path(path, "imageHeight"))
    fx = _number(need("focalLengthX"), join_path(path, "focalLengthX"), positive=True)
    fy = _number(need("focalLengthY"), join_path(path, "focalLengthY"), positive=True)
    cx = _number(need("principalPointX"), join_path(path, "principalPointX"))
    cy = _number(need("principalPointY"), join_path(path, "principalPointY"))
    model = need("model")
    model_path = join_path(path, "model")
    if not isinstance(model, str):
        raise CalibrationError(f"must be a string, not {_kind(model)}", path=model_path)
    if model not in MODEL_COEFFICIENT_COUNTS:
        known = ", ".join(MODEL_COEFFICIENT_COUNTS)
        raise CalibrationError(f"unknown model {model!r} (known: {known})", path=model_path)
    coefficients_path = join_path(path, "distortionCoefficients")
    has_field = "distortionCoefficients" in data
    if not has_field and model != "pinhole":
        raise CalibrationError(f"missing field (model {model!r} needs it)"
                               + did_you_mean("distortionCoefficients", data, path, CAMERA_FIELDS), path=coefficients_path)
    listed = data["distortionCoefficients"] if has_field else []
    if not isinstance(listed, list):
        raise CalibrationError(f"must be a list of numbers, not {_kind(listed)}", path=coefficients_path)
    counts = MODEL_COEFFICIENT_COUNTS[model]
    if len(listed) not in counts:  # before a million elements are looked at
        allowed = " or ".join(str(n) for n in counts)
        raise CalibrationError(f"model {model!r} takes {allowed} coefficients, not {len(listed)}",
                               path=coefficients_path)
    coefficients = _number_list(listed, coefficients_path)
    check_coefficient_ranges(model, coefficients, coefficients_path)
    imu_to_camera = parse_rigid_matrix(need("imuToCamera"), join_path(path, "imuToCamera"))
    shift = None
    if "imuToCameraShiftSeconds" in data:
        shift = _number(data["imuToCameraShiftSeconds"], join_path(path, "imuToCameraShiftSeconds"))
    extra = {k: v for k, v in data.items() if k not in CAMERA_FIELDS}
    return Camera(
        width, height, fx, fy, cx, cy, model, coefficients, imu_to_camera, extra, tuple(data), has_field, shift
    )


def parse_rigid_matrix(value: Any, path: str, tolerance: float = ROTATION_TOLERANCE) -> Matrix4:
    """A 4x4 rigid transform ``[[R, t], [0, 0, 0, 1]]``, values kept as read."""
    if not isinstance(value, list):
        raise CalibrationError(f"must be a 4x4 matrix (a list of 4 rows), not {_kind(value)}", path=path)
    if len(value) != 4:
        raise CalibrationError(f"must be a 4x4 matrix, has {len(value)} rows", path=path)
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != 4:
            what = f"{len(row)} values" if isinstance(row, list) else _kind(row)
            raise CalibrationError(f"row {i + 1} must be a list of 4 numbers, not {what}", path=path)
        rows.append(tuple(_number(v, f"{path}[{i}][{j}]") for j, v in enumerate(row)))
    if tuple(rows[3]) != (0, 0, 0, 1):
        raise CalibrationError("row 4 must be [0, 0, 0, 1]", path=path)
    error, det = rotation_error(rows)
    if not error <= tolerance:
        raise CalibrationError(
            f"the rotation part is not orthonormal (off by {error:.3g}, tolerance {tolerance:g})", path=path
        )
    if not det > 0:
        raise CalibrationError(f"the rotation part is a reflection (determinant {det:.6g})", path=path)
    return tuple(rows)


def rotation_error(rows: Sequence[Sequence]) -> tuple[float, float]:
    """How far the 3x3 part of ``rows`` (its first three rows and columns, numbers) is from a
    rotation: the largest entry of |R^T R - I| (NaN when an entry is: huge values overflow) and
    det R. In float64 without numpy, whose per-call overhead on a 3x3 was a tenth of a file's
    validation."""
    (a, b, c), (d, e, f), (g, h, i) = ([float(x) for x in row[:3]] for row in rows[:3])
    gram = (a * a + d * d + g * g - 1.0, a * b + d * e + g * h, a * c + d * f + g * i,
            b * b + e * e + h * h - 1.0, b * c + e * f + h * i, c * c + f * f + i * i - 1.0)
    deviations = [abs(x) for x in gram]
    error = math.nan if math.isnan(sum(deviations)) else max(deviations)
    return error, a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}" if len(value) < 40 else "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _number(value: Any, path: str, positive: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CalibrationError(f"must be a number, not {_kind(value)}", path=path)
    if isinstance(value, int) and value.bit_length() > 1023 and not _fits_double(value):
        raise CalibrationError("a whole number beyond the range of a double", path=path)
    if not math.isfinite(value):
        raise CalibrationError(f"must be finite, not {value!r}", path=path)
    if positive and not value > 0:
        raise CalibrationError(f"must be positive, not {value!r}", path=path)
    return value


def _fits_double(value: int) -> bool:
    try:
        float(value)
    except OverflowError:
        return False
    return True


def _image_size(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CalibrationError(f"must be a whole number of pixels, not {_kind(value)}", path=path)
    if value <= 0:
        raise CalibrationError(f"must be positive, not {value!r}", path=path)
    if value > MAX_IMAGE_SIZE:
        shown = str(value) if value < 10**20 else f"a whole number of {len(str(value))} digits:"
        raise CalibrationError(f"{shown} pixels is more than Blender's render resolution holds "
                               f"(at most {MAX_IMAGE_SIZE})", path=path)
    return value


def _number_list(value: Any, path: str) -> tuple:
    if not isinstance(value, list):
        raise CalibrationError(f"must be a list of numbers, not {_kind(value)}", path=path)
    return tuple(_number(v, f"{path}[{i}]") for i, v in enumerate(value))


def same_values(a: Any, b: Any) -> bool:
    """Equal as JSON values, key order included, every number of the same type and float64 bits."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(same_values(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same_values(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return isinstance(b, float) and struct.pack("<d", a) == struct.pack("<d", b)
    return type(a) is type(b) and a == b
