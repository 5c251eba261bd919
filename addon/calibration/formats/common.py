"""What the format modules share: a strict YAML loader that keeps every double and names the
file and field of what is wrong, a lossless float writer, atomic file writes and typed access
to the cameras of a document. It imports none of the format modules."""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
import yaml

from .. import document
from ..document import MODEL_COEFFICIENT_COUNTS
from ...errors import CalibrationError, did_you_mean, join_path
from ..files import read_input
from . import plain_yaml


# OpenCV order of the brown-conrady coefficients, for error messages.
BROWN_CONRADY_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
                       "s1", "s2", "s3", "s4", "tx", "ty")


IDENTITY_4 = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))


# Tolerance on R^T R - I for the rotation part of a rigid transform read from a file.
ROTATION_TOLERANCE = 1e-5


# --------------------------------------------------------------------------- reading YAML


#: what a constructor of PyYAML raises on a tagged value it cannot make (``!!int 1.5``,
#: ``!!bool maybe``, ``!!timestamp 2001-13-45``, ``!!binary`` that is not base64 ...)
_CONSTRUCTOR_FAILURES = (ValueError, KeyError, AttributeError, TypeError, OverflowError, IndexError)


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # libyaml when there
    """SafeLoader that rejects duplicate keys, reads ``1e-05`` as a float, knows OpenCV's
    ``!!opencv-matrix``, and turns a value its tag cannot make into a marked YAML error."""

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep=deep)
        except _CONSTRUCTOR_FAILURES as err:
            value = node.value if isinstance(node.value, str) else ""
            shown = f" {value[:40]!r}" if value else ""
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read{shown} as {tag} ({type(err).__name__})", node.start_mark) from None

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                except TypeError:
                    continue  # unhashable key: let PyYAML report it
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads 1e-05 or 1.5E5 as strings; Kalibr, OpenCV and repr() write them.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass(frozen=True)
class OpenCVMatrix:
    """The raw fields of an ``!!opencv-matrix`` node; checked by whoever reads it."""

    fields: dict
    line: int


def _construct_opencv_matrix(loader: _Loader, node):
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, "!!opencv-matrix must be a mapping with rows, cols, dt, data",
            node.start_mark)
    return OpenCVMatrix(loader.construct_mapping(node, deep=True), node.start_mark.line + 1)


_Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", _construct_opencv_matrix)


def read_source(source, file: str | None = None) -> tuple[str, str | None]:
    """Text and file name of ``source``.

    ``source`` is a path (``os.PathLike``, or a one-line ``str`` naming an existing file) or
    the YAML text itself. ``file`` overrides the name used in error messages.
    """
    if isinstance(source, bytes):
        try:
            source = source.decode("utf-8-sig")
        except UnicodeDecodeError as err:
            raise CalibrationError(f"not UTF-8 text (byte {err.start})", file=file) from None
    is_path = isinstance(source, os.PathLike) or (
        isinstance(source, str) and "\n" not in source and source.strip() != ""
        and os.path.lexists(source))
    if is_path:
        path = os.fspath(source)
        name = file or os.path.basename(path)
        if not os.path.lexists(path):
            raise CalibrationError("file not found", file=name)
        try:
            return read_input(path).decode("utf-8-sig"), name
        except UnicodeDecodeError as err:
            raise CalibrationError(f"not UTF-8 text (byte {err.start})", file=name) from None
        except CalibrationError as err:
            raise CalibrationError(err.message, err.path, name) from None
    if isinstance(source, str):
        if "\n" not in source and source.strip().lower().endswith((".yaml", ".yml")):
            # A one-line "text" naming a YAML file is a mistyped path, not a document.
            raise CalibrationError("file not found", file=file or os.path.basename(source.strip()))
        return source, file
    raise TypeError(f"expected YAML text or a path, got {type(source).__name__}")


def _blank_opencv_directive(text: str) -> str:
    # OpenCV writes "%YAML:1.0", which YAML parsers reject; blank it and keep line numbers.
    text = text.lstrip("\ufeff")
    first, newline, rest = text.partition("\n")
    if first.startswith("%YAML:"):
        return newline + rest
    return text


def parse_yaml(text: str, file: str | None = None) -> Any:
    """Parse YAML text; any problem becomes a CalibrationError naming the file, the line and,
    for a value that cannot be made, its YAML path. The values are then checked as a JSON
    document's are (``document.refuse_unwritable``): depth, numbers, text, no aliased nodes."""
    text = _blank_opencv_directive(text)
    _refuse_many_values(text, file)
    data = plain_yaml.read_plain(text, _Loader)  # the plain block YAML Kalibr writes, 3x faster
    if data is not None:
        if "*" in text:  # in a comment: the plain subset has no alias, but the checks stay the same
            _refuse_shared_nodes(data, file)
        document.refuse_unwritable(data, file)  # JSON values already: _plain would copy them
        return data
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        problem = err.problem or err.context or "syntax error"
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        path = _yaml_path(text, mark) if isinstance(err, yaml.constructor.ConstructorError) else None
        raise CalibrationError(f"not valid YAML: {problem}{where}", path, file) from None
    except yaml.YAMLError as err:
        raise CalibrationError(f"not valid YAML: {err}", file=file) from None
    except RecursionError:
        raise CalibrationError(f"not valid YAML: nested more than {document.MAX_DEPTH} levels deep", file=file) from None
    if "*" in text:  # an alias: without one no node is shared (the walk was a third of a read)
        _refuse_shared_nodes(data, file)
    try:
        plain = _plain(data)
    except RecursionError:
        raise CalibrationError(f"nested more than {document.MAX_DEPTH} levels deep", file=file) from None
    document.refuse_unwritable(plain, file)
    return data


def _plain(data):
    """``data`` as JSON values, to be checked like a JSON document: what YAML has besides
    (OpenCV matrices, dates, binary, sets, pairs, keys that are not text) as the nearest JSON
    value. Only the readers' own fields are taken from a YAML file; the rest need only be
    harmless. Called once ``_refuse_shared_nodes`` has bounded a tree with aliases (no cycle,
    depth at most ``MAX_DEPTH``, at most ``MAX_EXPANDED_VALUES`` values written out); a tree
    without is as deep as libyaml lets it be, at worst a RecursionError here."""
    if isinstance(data, OpenCVMatrix):
        data = data.fields
    if isinstance(data, dict):
        return {str(k): _plain(v) for k, v in data.items()}
    if isinstance(data, (list, tuple, set, frozenset)):
        return [_plain(v) for v in data]
    if isinstance(data, (bytes, bytearray)):
        return None
    if hasattr(data, "isoformat"):  # !!timestamp: a date or a datetime
        return data.isoformat()
    return data


def _constructed_children(value) -> list | None:
    """The values inside a constructed YAML value (a mapping's values, a list's, tuple's or set's
    items, an OpenCV matrix's fields), or None for a scalar: what ``_refuse_shared_nodes`` walks and
    ``_plain`` converts, so that the two agree on what a container is."""
    if isinstance(value, OpenCVMatrix):
        value = value.fields
    if isinstance(value, dict):
        return list(value.values())
    if isinstance(value, (list, tuple, set, frozenset)):  # !!pairs and !!omap give tuples
        return list(value)
    return None


#: how many values a YAML file may hold, and stand for once its aliases are expanded: a
#: calibration has a few hundred; building one costs PyYAML some microseconds, so this many
#: are read in well under a second
MAX_EXPANDED_VALUES = 100_000


def _refuse_many_values(text: str, file: str | None) -> None:
    """More than ``MAX_EXPANDED_VALUES`` values in the text itself are refused from libyaml's
    events, before PyYAML builds a node or a value of them (a 16 MiB list took minutes). A
    text of n characters holds at most 2n values (``[:,:]``: a mapping, a key and a value per
    two characters), so a short one is not scanned."""
    if 2 * len(text) <= MAX_EXPANDED_VALUES:
        return
    values = (yaml.ScalarEvent, yaml.AliasEvent, yaml.SequenceStartEvent, yaml.MappingStartEvent)
    count = 0
    try:
        for event in yaml.parse(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
            if isinstance(event, values):
                count += 1
                if count > MAX_EXPANDED_VALUES:
                    raise CalibrationError(f"more than {MAX_EXPANDED_VALUES} values (a calibration has a few "
                                           f"hundred)", file=file)
    except yaml.YAMLError:
        return  # the reader says what is wrong, with its line


def _refuse_shared_nodes(data, file: str | None) -> None:
    """Aliases (``*a``) of mappings and lists: a cycle is refused (it never ends), and so are
    aliases of aliases that stand for more than ``MAX_EXPANDED_VALUES`` values once written
    out ("billion laughs"). An iterative walk that sizes each node once."""
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack = [(data, 0, False)]
    while stack:
        value, depth, finished = stack.pop()
        items = _constructed_children(value)
        if items is None:
            continue
        key = id(value)
        if finished:
            open_nodes.discard(key)
            sizes[key] = 1 + sum(sizes.get(id(item), 1) for item in items)
            if sizes[key] > MAX_EXPANDED_VALUES:
                raise CalibrationError(f"its aliases stand for more than {MAX_EXPANDED_VALUES} values", file=file)
            continue
        if key in sizes:
            continue
        if key in open_nodes:
            raise CalibrationError("an alias (*name) inside the node it names: a cycle", file=file)
        if depth > document.MAX_DEPTH:
            raise CalibrationError(f"nested more than {document.MAX_DEPTH} levels deep", file=file)
        open_nodes.add(key)
        stack.append((value, depth, True))
        stack.extend((item, depth + 1, False) for item in items)


def _yaml_path(text: str, mark) -> str | None:
    """The YAML path (``cam0.intrinsics[2]``) of the node at ``mark``: found in the composed
    node tree, which needs no construction (so the failing value cannot fail again).

    The composed tree is a graph: an alias is the node it names, so a cycle (``&L [*L]``) loops
    and aliases of aliases stand for exponentially many paths. Each node is visited once (its
    first path in the text's order) and at most ``MAX_EXPANDED_VALUES`` nodes are looked at."""
    if mark is None:
        return None
    try:
        root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (yaml.YAMLError, RecursionError):
        return None
    visited: set[int] = set()
    stack = [(root, "")]
    while stack and len(visited) < MAX_EXPANDED_VALUES:
        node, path = stack.pop()
        if node is None or id(node) in visited:
            continue
        visited.add(id(node))
        if node.start_mark.index == mark.index and not isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
            return path or None
        children = []
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else "?"
                if key.start_mark.index == mark.index:
                    return join_path(path, name) if path else name
                children.append((value, join_path(path, name) if path else name))
        elif isinstance(node, yaml.SequenceNode):
            children = [(value, join_path(path, i)) for i, value in enumerate(node.value)]
        stack.extend(reversed(children))  # the first child is looked at first
    return None


def load_mapping(source, file: str | None = None) -> tuple[dict, "Fields"]:
    """Read ``source`` (text or path) as a YAML mapping; returns it with its ``Fields``."""
    text, name = read_source(source, file)
    data = parse_yaml(text, name)
    fields = Fields(name)
    if data is None:
        raise fields.error("the file is empty", None)
    if not isinstance(data, dict):
        raise fields.error(f"expected a mapping of fields at the top, got {describe(data)}", None)
    return data, fields


def describe(value) -> str:
    """A short description of a parsed YAML value, for error messages."""
    if isinstance(value, bool):
        return f"the boolean {value}"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the text {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, OpenCVMatrix):
        return "an !!opencv-matrix"
    if value is None:
        return "nothing"
    return type(value).__name__


_MISSING = object()


class Fields:
    """Typed access to values read from one file; every error names the file and path."""

    def __init__(self, file: str | None):
        self.file = file

    def error(self, message: str, path: str | None) -> CalibrationError:
        return CalibrationError(message, path, self.file)

    def get(self, mapping: dict, key: str, path: str, default=_MISSING):
        if key in mapping and mapping[key] is not None:
            return mapping[key]
        if default is not _MISSING:
            return default
        raise self.error("missing field" + did_you_mean(key, mapping, path), join_path(path, key))

    def mapping(self, value, path: str) -> dict:
        if not isinstance(value, dict):
            raise self.error(f"expected a mapping, got {describe(value)}", path)
        return value

    def string(self, value, path: str) -> str:
        if not isinstance(value, str):
            raise self.error(f"expected text, got {describe(value)}", path)
        return value

    def number(self, value, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"expected a number, got {describe(value)}", path)
        try:
            number = float(value)
        except OverflowError:
            raise self.error("a whole number beyond the range of a double", path) from None
        if not math.isfinite(number):
            raise self.error(f"expected a finite number, got {number!r}", path)
        return number

    def integer(self, value, path: str, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"expected a whole number, got {describe(value)}", path)
        if minimum is not None and value < minimum:
            raise self.error(f"must be at least {minimum}, got {value}", path)
        return int(value)

    def image_size(self, value, path: str) -> int:
        """An image width or height: what Blender's render resolution holds."""
        size = self.integer(value, path, 1)
        if size > document.MAX_IMAGE_SIZE:
            shown = str(size) if size < 10**20 else f"a whole number of {len(str(size))} digits:"
            raise self.error(f"{shown} pixels is more than Blender's render resolution holds "
                             f"(at most {document.MAX_IMAGE_SIZE})", path)
        return size

    def numbers(self, value, path: str, counts: Iterable[int] | None = None) -> list[float]:
        if not isinstance(value, list):
            raise self.error(f"expected a list of numbers, got {describe(value)}", path)
        if counts is not None:
            counts = tuple(counts)
            if len(value) not in counts:
                raise self.error(f"expected {_count_text(counts)} numbers, got {len(value)}", path)
        return [self.number(item, join_path(path, i)) for i, item in enumerate(value)]

    def matrix(self, value, path: str, rows: int, cols: int, allow_flat: bool = False) -> list[list[float]]:
        """A rows x cols matrix given as nested lists (or, if allowed, one flat list)."""
        if allow_flat and isinstance(value, list) and len(value) == rows * cols and not any(
                isinstance(item, list) for item in value):
            flat = self.numbers(value, path)
            return [flat[r * cols:(r + 1) * cols] for r in range(rows)]
        shape = f"{rows} rows of {cols} numbers" + (f" (or {rows * cols} numbers)" if allow_flat else "")
        if not isinstance(value, list) or len(value) != rows:
            raise self.error(f"expected {shape}, got {describe(value)}", path)
        result = []
        for r, row in enumerate(value):
            row_path = join_path(path, r)
            if not isinstance(row, list) or len(row) != cols:
                raise self.error(f"expected a row of {cols} numbers, got {describe(row)}", row_path)
            result.append([self.number(item, join_path(row_path, c)) for c, item in enumerate(row)])
        return result

    def rigid(self, value, path: str, allow_flat: bool = False) -> list[list[float]]:
        """A 4x4 rigid transform: last row [0, 0, 0, 1] and an orthonormal, right-handed R."""
        matrix = self.matrix(value, path, 4, 4, allow_flat)
        check_rigid(matrix, path, self.file)
        return matrix


def _count_text(counts: Sequence[int]) -> str:
    if len(counts) == 1:
        return str(counts[0])
    return ", ".join(str(c) for c in counts[:-1]) + f" or {counts[-1]}"


def check_rigid(matrix, path: str | None, file: str | None = None) -> None:
    """Raise unless ``matrix`` (4x4 lists) is a rigid transform."""
    if [float(x) for x in matrix[3]] != [0.0, 0.0, 0.0, 1.0]:
        raise CalibrationError(f"row 4 must be [0, 0, 0, 1], got {list(matrix[3])}", path, file)
    error, det = document.rotation_error(matrix)
    if not error <= ROTATION_TOLERANCE or not det > 0.0:
        raise CalibrationError(
            f"the 3x3 part is not a rotation (|R^T R - I| = {error:.2g}, det = {det:.6g})", path, file)


# --------------------------------------------------------------------------- transforms


def is_identity(matrix) -> bool:
    return all(float(matrix[r][c]) == (1.0 if r == c else 0.0) for r in range(4) for c in range(4))


def rigid_inverse(matrix) -> list[list[float]]:
    """Inverse of a rigid 4x4 transform: [R^T, -R^T t; 0 0 0 1]."""
    array = np.asarray(matrix, dtype=np.float64)
    rotation_t = array[:3, :3].T
    result = np.eye(4)
    result[:3, :3] = rotation_t
    result[:3, 3] = -rotation_t @ array[:3, 3]
    return result.tolist()


def relative_transform(imu_to_target, imu_to_source) -> list[list[float]]:
    """``source_to_target = imu_to_target @ inv(imu_to_source)``.

    The manual's T_0->1 = T_IMU->Cam1 . T_IMU->Cam0^-1. When ``imu_to_source`` is exactly
    the identity the result is an exact copy of ``imu_to_target``, so a camera-referenced
    chain converts back bit for bit.
    """
    if is_identity(imu_to_source):
        return [[float(x) for x in row] for row in imu_to_target]
    product = np.asarray(imu_to_target, dtype=np.float64) @ np.asarray(rigid_inverse(imu_to_source))
    product[3] = (0.0, 0.0, 0.0, 1.0)
    return product.tolist()


def compose(source_to_target, imu_to_source) -> list[list[float]]:
    """``imu_to_target = source_to_target @ imu_to_source`` (exact copy if ``imu_to_source`` is I)."""
    if is_identity(imu_to_source):
        return [[float(x) for x in row] for row in source_to_target]
    product = np.asarray(source_to_target, dtype=np.float64) @ np.asarray(imu_to_source, dtype=np.float64)
    product[3] = (0.0, 0.0, 0.0, 1.0)
    return product.tolist()


def identity() -> list[list[float]]:
    return [list(row) for row in IDENTITY_4]


# --------------------------------------------------------------------------- documents


@dataclass
class Camera:
    """One camera of a document, checked and as float64 Python numbers."""

    index: int
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    model: str
    coefficients: list[float]
    imu_to_camera: list[list[float]] | None
    #: ``imuToCameraShiftSeconds``, None when the document has none
    imu_to_camera_shift: float | None = None

    @property
    def path(self) -> str:
        return f"cameras[{self.index}]"

    def coefficient_path(self, i: int) -> str:
        return f"{self.path}.distortionCoefficients[{i}]"

    def require_imu_to_camera(self) -> list[list[float]]:
        if self.imu_to_camera is None:
            raise CalibrationError("missing field", f"{self.path}.imuToCamera")
        return self.imu_to_camera


def make_camera(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                model: str, coefficients: Sequence[float], imu_to_camera) -> dict:
    """A calibration.json camera dict, keys in the manual's order, the coefficients in its form:
    OpenCV's ``brown-conrady`` 4 or 5 (a ROS ``plumb_bob``, an OpenCV ``D``) as 8 and 12 as 14,
    zeros added (``document.manual_coefficients``: the same lens), the counts the SDK reads."""
    return {
        "imageWidth": int(width),
        "imageHeight": int(height),
        "focalLengthX": float(fx),
        "focalLengthY": float(fy),
        "principalPointX": float(cx),
        "principalPointY": float(cy),
        "model": model,
        "distortionCoefficients": [float(c) for c in document.manual_coefficients(model, coefficients)],
        "imuToCamera": [[float(x) for x in row] for row in imu_to_camera],
    }


def document_cameras(document) -> list[Camera]:
    """The checked cameras of a calibration document (raises CalibrationError)."""
    fields = Fields(None)
    fields.mapping(document, "")
    cameras = fields.get(document, "cameras", "")
    if not isinstance(cameras, list) or not cameras:
        raise fields.error("expected a non-empty list of cameras", "cameras")
    result = []
    for index, camera in enumerate(cameras):
        path = join_path("cameras", index)
        fields.mapping(camera, path)
        width = fields.image_size(fields.get(camera, "imageWidth", path), join_path(path, "imageWidth"))
        height = fields.image_size(fields.get(camera, "imageHeight", path), join_path(path, "imageHeight"))
        numbers = [fields.number(fields.get(camera, key, path), join_path(path, key))
                   for key in ("focalLengthX", "focalLengthY", "principalPointX", "principalPointY")]
        model = fields.string(fields.get(camera, "model", path), join_path(path, "model"))
        if model not in MODEL_COEFFICIENT_COUNTS:
            raise fields.error(f"unknown model {model!r}; expected one of "
                               f"{', '.join(MODEL_COEFFICIENT_COUNTS)}", join_path(path, "model"))
        coefficients = fields.numbers(
            fields.get(camera, "distortionCoefficients", path, []),
            join_path(path, "distortionCoefficients"), MODEL_COEFFICIENT_COUNTS[model])
        imu_to_camera = None
        if camera.get("imuToCamera") is not None:
            imu_to_camera = fields.rigid(camera["imuToCamera"], join_path(path, "imuToCamera"))
        shift = None
        if "imuToCameraShiftSeconds" in camera:
            shift = fields.number(camera["imuToCameraShiftSeconds"], join_path(path, "imuToCameraShiftSeconds"))
        result.append(Camera(index, width, height, *numbers, model, coefficients, imu_to_camera, shift))
    return result


def dropped(what: str, path: str, why: str = "") -> str:
    """The warning for a value a conversion cannot carry: ``cameras[0].imuToOutput: Kalibr
    camchain cannot hold it; dropped``."""
    return f"{path}: {what} cannot hold it{f' ({why})' if why else ''}; dropped"


def unheld_fields(document, what: str, camera_fields: Sequence[str], top_fields: Sequence[str] = ("cameras",),
                  cameras: Iterable[int] | None = None) -> list[str]:
    """A ``dropped`` warning for every field of a calibration document that a format ``what``
    does not write: the top-level fields not in ``top_fields``, and the fields not in
    ``camera_fields`` of the cameras ``cameras`` (default: all). Unknown fields count too."""
    warnings = [dropped(what, key) for key in document if key not in top_fields]
    entries = document.get("cameras") or []
    for index in range(len(entries)) if cameras is None else cameras:
        path = join_path("cameras", index)
        warnings += [dropped(what, join_path(path, key)) for key in entries[index] if key not in camera_fields]
    return warnings


#: the camera fields every format here writes (the intrinsics)
INTRINSIC_FIELDS = ("imageWidth", "imageHeight", "focalLengthX", "focalLengthY", "principalPointX", "principalPointY",
                    "model", "distortionCoefficients")


def first_nonzero(values: Sequence[float], start: int) -> int | None:
    """Index of the first value from ``start`` on that is not zero, or None."""
    for i in range(start, len(values)):
        if values[i] != 0.0:
            return i
    return None


def equidistant_coefficients(camera: "Camera", what: str) -> list[float]:
    """k0..k3 of a kannala-brandt4 camera, or of a kannala-brandt18 one whose extra terms are 0;
    ``what`` names the target (``"Kalibr equidistant"``) in the error for one that has more."""
    c = camera.coefficients
    extra = first_nonzero(c, 4)
    if extra is not None:
        raise CalibrationError(f"{what} has only k0..k3 (k1..k4 in OpenCV's names); kannala-brandt18 coefficient "
                               f"{extra} = {c[extra]!r} cannot be written", camera.coefficient_path(extra))
    return c[:4]


# --------------------------------------------------------------------------- writing YAML


def yaml_float(value, path: str | None = None) -> str:
    """Shortest text that reads back as the same double in YAML 1.1 and 1.2 readers.

    ``repr`` round-trips, but its ``1e-05`` is a string to YAML 1.1 readers (PyYAML, so
    Kalibr); ``1.0e-05`` is a float to all of them. NaN and infinity are refused.
    """
    if isinstance(value, bool):
        raise CalibrationError(f"expected a number, got {value!r}", path)
    number = float(value)
    if not math.isfinite(number):
        raise CalibrationError(f"cannot write the non-finite number {number!r}", path)
    text = repr(number)
    if "e" in text and "." not in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def yaml_floats(values: Iterable, path: str | None = None) -> str:
    """A YAML flow list of floats, e.g. ``[458.654, 457.296]``."""
    return "[" + ", ".join(yaml_float(v, path) for v in values) + "]"


_PLAIN = re.compile(r"^[A-Za-z/_][A-Za-z0-9_./-]*$")


_YAML_WORDS = {"y", "n", "yes", "no", "true", "false", "on", "off", "null", "none", "nan", "inf"}


def yaml_string(text: str) -> str:
    """``text`` as a YAML scalar: plain when unambiguous, else double-quoted."""
    if _PLAIN.match(text) and text.lower() not in _YAML_WORDS:
        return text
    escaped = (text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
               .replace("\t", "\\t").replace("\r", "\\r"))
    return f'"{escaped}"'
