"""Batch work on calibration files without Blender: validate, convert, compose, check.

Each operation takes many inputs and returns one :class:`FileResult` per file; a bad file is
reported with its field path and the others go on. The command line (``addon/cli.py``) prints them.
"""

from __future__ import annotations

import glob
import json
import os
import re
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from .calibration import document, json_text
from .geometry import extrinsics
from .calibration.document import Calibration
from .errors import CalibrationError
from .calibration import files
from .calibration.files import read_input

#: format name -> (reader module attribute, default output suffix)
FORMATS = ("json", "kalibr", "ros", "opencv")
SUFFIXES = {"json": ".json", "kalibr": "-camchain.yaml", "ros": ".yaml", "opencv": "-stereo.yaml"}
INPUT_EXTENSIONS = (".json", ".yaml", ".yml")
#: how an output's name tells its format (inputs are told by their content)
OUTPUT_NAME_RULE = ("*.json is calibration.json, *camchain*.yaml Kalibr, *camera_info*.yaml ROS, "
                    "*-stereo.yaml OpenCV stereo")


@dataclass
class FileResult:
    """What happened to one input file."""

    path: str
    ok: bool
    format: str = ""
    error: CalibrationError | None = None
    outputs: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)
    #: what a person should know although the file passed (a value a format cannot hold, an
    #: empty image): one line each, printed after the file's line and carried in the JSON
    warnings: list[str] = field(default_factory=list)

    def line(self) -> str:
        """One line for a person: ``OK path (…)`` or ``FAIL path: field: message``; a newline or
        another control character in a name or a message is shown escaped, so one file is one line."""
        if not self.ok:
            where = f"{self.error.path}: " if self.error and self.error.path else ""
            return one_line(f"FAIL {self.path}: {where}{self.error.message if self.error else 'failed'}")
        text = f"OK   {self.path}"
        summary = self.details.get("summary")
        if summary:
            text += f" ({summary})"
        if self.outputs:
            text += " -> " + ", ".join(self.outputs)
        lines = [one_line(text)] + [one_line(f"WARN {self.path}: {w}") for w in self.warnings]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": _text(self.path), "ok": self.ok, "format": self.format or None}
        if self.error is not None:
            out["error"] = {"file": _text(self.error.file), "path": _text(self.error.path), "message": _text(self.error.message)}
        if self.outputs:
            out["outputs"] = [_text(o) for o in self.outputs]
        out["warnings"] = [_text(w) for w in self.warnings]
        out.update({k: v for k, v in self.details.items() if k != "summary"})
        return out


def _text(value: str | None) -> str | None:
    """Text that can be printed and encoded: a file name that is not UTF-8 (Python keeps its
    bytes as lone surrogates) shows them escaped (``\\udcff``)."""
    if value is None:
        return None
    return value.encode("utf-8", "backslashreplace").decode("utf-8") if _has_surrogate(value) else value


def _has_surrogate(value: str) -> bool:
    try:
        value.encode("utf-8")
        return False
    except UnicodeEncodeError:
        return True


def one_line(text: str) -> str:
    """``text`` on one line: control characters (newline, tab, ...) escaped, as ``repr`` would."""
    text = _text(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or c == " " else repr(c)[1:-1] for c in text)


# --------------------------------------------------------------------------------------------
# formats


def detect_format(path: str | os.PathLike, text: str | None = None) -> str:
    """``json``, ``kalibr``, ``ros``, ``opencv``, ``kalibr-target`` or ``kalibr-imu``, from the name and
    content.

    A text that opens with ``{`` or ``[`` is JSON or YAML in flow style (``{cam0: {...}}``, which
    may also be valid JSON): parsing tells which. JSON with a ``cameras`` field is calibration.json;
    a text that names no YAML format's fields is read as JSON too, so that a syntax error is
    reported by the JSON reader, with line and column."""
    name = os.fspath(path).lower()
    if name.endswith(".json"):
        return "json"
    if text is None:
        text = read_input(path).decode("utf-8", errors="replace")
    head = text.lstrip("\ufeff \t\r\n")
    flow = head[:1] in ("{", "[")
    if flow and _is_calibration_json(head):
        return "json"
    if "camera_model" in text:  # Kalibr, also when copied as OpenCV FileStorage (%YAML:1.0)
        return "kalibr"
    if head.startswith("%YAML:1") or "!!opencv-matrix" in text:
        return "opencv"
    if "camera_matrix" in text and "image_width" in text:
        return "ros"
    if "target_type" in text:
        return "kalibr-target"
    if "gyroscope_noise_density" in text:  # Kalibr's imu.yaml (a recording's IMU noise)
        return "kalibr-imu"
    if flow:
        return "json"
    raise CalibrationError(
        "cannot tell the format (not calibration.json, Kalibr camchain, ROS camera_info or OpenCV stereo YAML)",
        file=os.path.basename(os.fspath(path)),
    )


def _is_calibration_json(text: str) -> bool:
    """Whether ``text`` parses as JSON and is not a mapping without ``cameras`` (which may be a
    YAML format written in JSON's syntax). Nesting too deep for the parser counts as JSON: the
    JSON reader refuses it with its own message."""
    try:
        data = json.loads(text)
    except RecursionError:
        return True
    except ValueError:
        return False
    return not isinstance(data, dict) or "cameras" in data


def output_format(path: str | os.PathLike, to: str | None) -> str:
    if to:
        if to not in FORMATS:
            raise CalibrationError(f"unknown output format {to!r} (known: {', '.join(FORMATS)})")
        return to
    name = os.path.basename(os.fspath(path)).lower()
    if name.endswith(".json"):
        return "json"
    if name.endswith((".yaml", ".yml")):
        stem = name.rsplit(".", 1)[0]
        if "camchain" in stem:
            return "kalibr"
        if "camera_info" in stem:
            return "ros"
        if stem.endswith("-stereo") or stem == "stereo":
            return "opencv"
    raise CalibrationError(f"cannot tell the output format from the name {os.path.basename(os.fspath(path))!r}: "
                           f"{OUTPUT_NAME_RULE}; or give --to ({', '.join(FORMATS)})")


def load_any(path: str | os.PathLike, fmt: str | None = None,
             warnings: list[str] | None = None) -> tuple[Calibration, str]:
    """Read and validate a calibration in any supported format. ``warnings``: a list to append
    what calibration.json cannot hold of another format's file to (one line per field)."""
    calibration, fmt, _text = load_any_with_text(path, fmt, warnings)
    return calibration, fmt


def load_any_with_text(path: str | os.PathLike, fmt: str | None = None,
                       warnings: list[str] | None = None) -> tuple[Calibration, str, str | None]:
    """``load_any``, and the file's text when it is a calibration.json (for an export that keeps
    the spelling of unchanged values, ``document.dump(..., keep_text=)``)."""
    name = os.path.basename(os.fspath(path))
    data = read_input(path)  # once: a FIFO, a device or a huge file is refused here
    return parse_any(data, name, fmt, warnings)


def parse_any(data: bytes, name: str | None = None, fmt: str | None = None,
              warnings: list[str] | None = None) -> tuple[Calibration, str, str | None]:
    """``load_any_with_text`` of a file's bytes ``data``: ``name`` (the file's base name, or
    None) is what errors name and, ending in ``.json``, tells the format when ``fmt`` does not."""
    fmt = fmt or detect_format(name or "", data.decode("utf-8", errors="replace"))
    if fmt not in FORMATS + ("kalibr-target", "kalibr-imu"):
        raise CalibrationError(f"unknown input format {fmt!r} (known: {', '.join(FORMATS)})", file=name)
    if fmt == "json":
        calibration = document.loads(data, file=name)
        if warnings is not None:
            warnings += document.manual_form_warnings(calibration, name)
        return calibration, fmt, data.decode("utf-8-sig")
    if fmt == "kalibr-target":
        raise CalibrationError("a Kalibr calibration target, not a camera calibration", file=name)
    if fmt == "kalibr-imu":
        raise CalibrationError("a Kalibr IMU noise model, not a camera calibration", file=name)
    reader = _readers()[fmt]
    data = reader(data, file=name, warnings=warnings)
    try:
        return document.parse_calibration(data), fmt, None
    except CalibrationError as err:
        raise err.with_file(name) from None


def save_any(calibration: Calibration, path: str | os.PathLike, fmt: str, camera: int = 0,
             warnings: list[str] | None = None) -> None:
    """Write atomically in ``fmt``; an existing file is only replaced by a complete new one.
    ``warnings``: a list to append what ``fmt`` cannot hold to (one line per field; calibration.json
    holds everything)."""
    files.write_text_atomic(path, dumps_any(calibration, fmt, camera, warnings))


def dumps_any(calibration: Calibration, fmt: str, camera: int = 0, warnings: list[str] | None = None, *,
              cameras: tuple[int, int] = (0, 1), keep_text: str | None = None) -> str:
    """The text ``save_any`` writes: ``camera`` is the one camera of a ROS file, ``cameras`` the
    pair of an OpenCV stereo file, ``keep_text`` the text a calibration.json came from
    (``json_text.validated_text``)."""
    from .calibration.formats import kalibr, opencv_stereo, ros_camera_info

    if keep_text is not None and fmt != "json":
        raise CalibrationError(f"keep_text is the text of a calibration.json: not for {fmt!r}")
    if fmt == "json":
        return json_text.validated_text(calibration, keep_text)
    data = calibration.to_json()
    if fmt == "kalibr":
        return kalibr.write_kalibr(data, warnings=warnings)
    if fmt == "ros":
        return ros_camera_info.write_ros_camera_info(data, camera, warnings=warnings)
    if fmt == "opencv":
        return opencv_stereo.write_opencv_stereo(data, cameras=cameras, warnings=warnings)
    raise CalibrationError(f"unknown output format {fmt!r} (known: {', '.join(FORMATS)})")


def _readers() -> dict[str, Callable[..., dict]]:
    from .calibration.formats import kalibr, opencv_stereo, ros_camera_info

    return {"kalibr": kalibr.read_kalibr, "ros": ros_camera_info.read_ros_camera_info,
            "opencv": opencv_stereo.read_opencv_stereo}


def summary(calibration: Calibration) -> str:
    models = ", ".join(f"{c.model}/{len(c.distortion_coefficients)}" for c in calibration.cameras)
    output = ", imuToOutput" if calibration.imu_to_output is not None else ""
    return f"{len(calibration.cameras)} camera(s): {models}{output}"


# --------------------------------------------------------------------------------------------
# inputs


def expand_inputs(patterns: Iterable[str]) -> list[str]:
    """Files, globs (``calib/*.json``, ``**``) and directories (their calibration files), in order."""
    out: list[str] = []
    seen = set()

    def add(path: str):
        key = os.path.abspath(path)
        if key not in seen:
            seen.add(key)
            out.append(path)

    for pattern in patterns:
        if os.path.isdir(pattern):
            for root, dirs, files in os.walk(pattern):
                dirs.sort()
                for name in sorted(files):
                    if name.lower().endswith(INPUT_EXTENSIONS) and not name.startswith("."):
                        add(os.path.join(root, name))
        elif glob.has_magic(pattern):
            matches = _glob(pattern)
            for match in matches:
                if os.path.isfile(match):
                    add(match)
            if not matches:
                add(pattern)  # reported as unreadable, not silently dropped
        else:
            add(pattern)
    return out


def _glob(pattern: str) -> list[str]:
    """Sorted matches of a glob. ``**`` (any folders) is matched on a walk that never follows a
    symbolic link to a folder, so a link loop cannot make it run forever; names starting with
    a dot are skipped, as ``glob`` does."""
    if "**" not in pattern:
        return sorted(glob.glob(pattern))
    parts = pattern.replace(os.sep, "/").split("/")
    fixed = []
    for part in parts:
        if glob.has_magic(part):
            break
        fixed.append(part)
    base = "/".join(fixed) if fixed else "."
    if fixed == [""]:
        base = "/"
    matcher = re.compile(_glob_regex("/".join(parts)))
    found = []
    for root, dirs, files in os.walk(base, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for name in files:
            if name.startswith("."):
                continue
            path = os.path.join(root, name)
            shown = path[2:] if not fixed and path.startswith("./") else path
            if matcher.fullmatch(shown.replace(os.sep, "/")):
                found.append(shown)
    return sorted(found)


def _glob_regex(pattern: str) -> str:
    """A regular expression for a glob with ``**``: ``**/`` is any folders (none too), ``*``
    and ``?`` stay within one name, ``[...]`` is a set of characters."""
    out, i = [], 0
    while i < len(pattern):
        if pattern.startswith("**/", i):
            out.append("(?:[^/]*/)*")
            i += 3
        elif pattern.startswith("**", i):
            out.append(".*")
            i += 2
        elif pattern[i] == "*":
            out.append("[^/]*")
            i += 1
        elif pattern[i] == "?":
            out.append("[^/]")
            i += 1
        elif pattern[i] == "[" and "]" in pattern[i + 2:]:
            end = pattern.index("]", i + 2)
            body = pattern[i + 1:end]
            out.append("[" + ("^" + re.escape(body[1:]) if body.startswith("!") else re.escape(body)) + "]")
            i = end + 1
        else:
            out.append(re.escape(pattern[i]))
            i += 1
    return "".join(out)


#: with ``True`` (the command line's ``--debug``), an unexpected failure prints its traceback
DEBUG = False


def run_each(paths: Sequence[str], work: Callable[[str], FileResult]) -> list[FileResult]:
    """``work`` on each path; whatever goes wrong with one file is that file's error, and the
    others go on. A failure that is not a ``CalibrationError`` is a bug of ours: it is reported
    as an internal error in one line (its traceback on stderr with ``DEBUG``)."""
    return [_guarded(path, work) for path in paths]


def _guarded(path: str, work: Callable[[str], Any]) -> Any:
    """``work(path)``, or the ``FileResult`` of its failure (as ``run_each`` reports it)."""
    name = os.path.basename(path)
    try:
        return work(path)
    except CalibrationError as err:
        return FileResult(path, False, error=err if err.file else err.with_file(name))
    except OSError as err:
        return FileResult(path, False, error=CalibrationError(f"cannot write: {err.strerror or err}", file=name))
    except Exception as err:  # noqa: BLE001  (one file's failure must not end the batch)
        return FileResult(path, False, error=internal_error(err, name))


@dataclass
class Planned:
    """One input's work split in two, so that a batch can see every output before it writes
    any: ``outputs`` (known once the input is read: a ROS file per camera, a file per rig) and
    ``finish``, which writes them and returns the input's result."""

    outputs: list[str]
    finish: Callable[[], FileResult]


def run_planned(paths: Sequence[str], plan: Callable[[str], Planned], into_folder: bool = False) -> list[FileResult]:
    """``plan`` every input (each failure that file's error, as ``run_each``), then write.

    Before anything is written, an input whose output another input would write too, or whose
    output is another input of the run, fails naming the other, and nothing is written for
    it: one output is never written twice in a run, nor an input replaced before it is read.
    With ``into_folder`` each output's folder is made (the mirrored tree under ``-o``)."""
    steps = [_guarded(path, plan) for path in paths]
    inputs = {_same_file_key(path): path for path in paths}
    writers: dict[str, list[str]] = {}
    for path, step in zip(paths, steps):
        if isinstance(step, Planned):
            for target in step.outputs:
                owners = writers.setdefault(_same_file_key(target), [])
                if path not in owners:
                    owners.append(path)
    results = []
    for path, step in zip(paths, steps):
        if isinstance(step, Planned):
            clash = _output_clash(path, step.outputs, inputs, writers)
            step = FileResult(path, False, error=clash) if clash else _guarded(path, lambda _: _finish(step, into_folder))
        results.append(step)
    return results


def _finish(step: Planned, into_folder: bool) -> FileResult:
    if into_folder:
        for target in step.outputs:
            make_folder(os.path.dirname(target) or os.curdir)
    return step.finish()


def _output_clash(path: str, outputs: Sequence[str], inputs: dict[str, str],
                  writers: dict[str, list[str]]) -> CalibrationError | None:
    """Why ``path`` may not write ``outputs``: it would write one twice, another input writes
    one too, or one is another input of the run; ``None`` when it may."""
    name = os.path.basename(path)
    keys = [_same_file_key(target) for target in outputs]
    for target, key in zip(outputs, keys):
        if keys.count(key) > 1:
            return CalibrationError(f"would write {target} twice: refused, nothing written", "-o", name)
        others = [other for other in writers.get(key, ()) if other != path]
        if others:
            return CalibrationError(f"{target} would also be the output of {', '.join(others)}: refused, nothing "
                                    "written for either (one output per input)", "-o", name)
        if inputs.get(key, path) != path:
            return CalibrationError(f"{target} is another input of this run ({inputs[key]}): refused, nothing "
                                    "written (give another -o)", "-o", name)
    return None


def _same_file_key(path: str) -> str:
    """One key for every spelling of a file's path (relative, ``..``, a linked folder)."""
    return os.path.normcase(os.path.realpath(path))


def internal_error(err: Exception, file: str | None = None) -> CalibrationError:
    """A failure that is not a ``CalibrationError`` (a bug of ours) as one line to report; its
    traceback goes to stderr with ``DEBUG``. Call it inside the ``except`` that caught ``err``."""
    if DEBUG:
        traceback.print_exc(file=sys.stderr)
    return CalibrationError(f"internal error, please report it: {type(err).__name__}: {str(err)[:200]}", file=file)


# --------------------------------------------------------------------------------------------
# operations


def validate(paths: Sequence[str], fmt: str | None = None) -> list[FileResult]:
    def work(path):
        found = fmt or detect_format(path)
        if found == "kalibr-target":
            from .calibration.formats import kalibr_target

            target = kalibr_target.load(path)
            return FileResult(path, True, found, details={"summary": target_summary(target)})
        if found == "kalibr-imu":
            from .synthetic.trajectory import load_imu_noise

            noise = load_imu_noise(path)
            return FileResult(path, True, found, details={"summary": "IMU noise: " + ", ".join(
                f"{key} {getattr(noise, key):g}" for key in ("gyroscope_noise_density", "accelerometer_noise_density"))})
        calibration, found = load_any(path, found)
        return FileResult(path, True, found, details={"summary": summary(calibration), "cameras": len(calibration.cameras)},
                          warnings=document.manual_form_warnings(calibration, path))

    return run_each(paths, work)


def target_summary(target) -> str:
    from .calibration.formats import kalibr_target

    if isinstance(target, kalibr_target.AprilGrid):
        return (f"AprilGrid {target.tag_cols}x{target.tag_rows}, tagSize {target.tag_size:.6g} m, spacing {target.tag_spacing:g}, "
                f"{target.width:.4g} x {target.height:.4g} m")
    return f"checkerboard {target.target_cols}x{target.target_rows} corners, {target.col_spacing:g} x {target.row_spacing:g} m"


def make_target(kind: str, cols: int, rows: int, output: str, *, tag_size: float | None = None,
                measured_width: float | None = None, spacing: float | None = None,
                row_spacing: float | None = None) -> FileResult:
    """Write a Kalibr target YAML. For an AprilGrid give ``tag_size``, or the ``measured_width``
    of the whole printed or on-screen grid, edge to edge (tagSize = width / (cols + (cols + 1) spacing))."""
    from .calibration.formats import kalibr_target

    def work(_):
        files.check_output(output)
        if kind == "aprilgrid":
            gap = 0.3 if spacing is None else spacing
            if (tag_size is None) == (measured_width is None):
                raise CalibrationError("give either --tag-size or --measured-width", "tagSize")
            size = tag_size if tag_size is not None else kalibr_target.aprilgrid_tag_size(measured_width, cols, gap)
            target = kalibr_target.AprilGrid(cols, rows, size, gap)
        elif kind == "checkerboard":
            if spacing is None:
                raise CalibrationError("give --spacing (the square size in metres)", "colSpacingMeters")
            target = kalibr_target.Checkerboard(cols, rows, spacing, spacing if row_spacing is None else row_spacing)
        else:
            raise CalibrationError(f"unknown target type {kind!r} (aprilgrid or checkerboard)", "target_type")
        kalibr_target.dump(target, output)
        return FileResult(output, True, "kalibr-target", outputs=[output], details={"summary": target_summary(target)})

    return run_each([output], work)[0]


def output_path_for(path: str, output_dir: str, fmt: str, tag: str = "", root: str | None = None) -> str:
    """``DIR/<input stem><tag><format suffix>``, e.g. ``out/rig-rectified.json``, in the input's
    folder mirrored under ``DIR`` (see :func:`output_in_folder`)."""
    stem = Path(path).name
    for suffix in INPUT_EXTENSIONS:
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
    return output_in_folder(path, output_dir, stem + tag + SUFFIXES[fmt], root)


def output_in_folder(path: str, output_dir: str, name: str, root: str | None = None) -> str:
    """``output_dir/<path's folder relative to root>/name``: the input tree mirrored under the
    output folder, as ``cp --parents`` and ``rsync -R`` do, so inputs of one name in different
    folders get different outputs. ``root`` is the inputs' :func:`common_folder` (default: the
    input's own folder, a flat output). An output that would replace its input is refused."""
    folder = os.path.dirname(os.path.abspath(path))
    relative = os.path.relpath(folder, root or folder)
    target = os.path.normpath(os.path.join(output_dir, relative, name))
    if _same_file_key(target) == _same_file_key(path):
        raise CalibrationError(f"the output {target} would replace the input: give another -o folder", "-o",
                               os.path.basename(path))
    return target


def common_folder(paths: Sequence[str]) -> str | None:
    """The deepest folder holding every one of ``paths`` (absolute), ``None`` for no paths."""
    folders = [os.path.dirname(os.path.abspath(p)) for p in paths]
    return os.path.commonpath(folders) if folders else None


def names_many(patterns: Iterable[str]) -> bool:
    """Whether the inputs as given name a set of files (a folder or a glob), however many it holds."""
    return any(os.path.isdir(p) or glob.has_magic(p) for p in patterns)


def make_folder(output: str) -> None:
    """Make the output folder ``output`` (and its parents), or say why it cannot be made."""
    if os.path.exists(output) and not os.path.isdir(output):
        raise CalibrationError(f"{output} is a file; the outputs of several inputs go into a folder", "-o")
    try:
        os.makedirs(output, exist_ok=True)
    except OSError as err:
        raise CalibrationError(f"cannot make the output folder {output}: {err.strerror or err}", "-o") from None


def convert(inputs: Sequence[str], output: str, to: str | None = None, fmt: str | None = None,
            camera: int | None = None, into_folder: bool = False) -> list[FileResult]:
    """``convert IN OUT`` (one file) or, ``into_folder``, ``convert IN... -o DIR`` (each into
    DIR, the inputs' tree mirrored there). Every input is read before any output is written:
    two inputs that would write one file both fail (:func:`run_planned`)."""
    if into_folder and not to:
        raise CalibrationError("give --to (json, kalibr, ros, opencv) when converting into a folder")
    if into_folder:
        files.check_output_folder(output)  # before the work
    else:
        files.check_output(output)
    root = common_folder(inputs)

    def plan(path):
        warnings: list[str] = []  # what the input has that calibration.json cannot hold (or the SDK cannot read)
        calibration, found = load_any(path, fmt, warnings)
        target_format = to if into_folder else output_format(output, to)
        if target_format == "json":
            # a calibration.json is made for the SDK: in the manual's form, said instead of the advice to make it
            advice = set(document.manual_form_warnings(calibration, os.path.basename(path)))
            warnings = [w for w in warnings if w not in advice] + document.manual_form_warnings(calibration, written=True)
            calibration = document.in_manual_form(calibration)
        base = output_path_for(path, output, target_format, root=root) if into_folder else output
        if target_format == "ros" and camera is None and len(calibration.cameras) > 1:
            # ROS holds one camera per file: one file per camera
            stem, ext = os.path.splitext(base)
            writes = [(f"{stem}_cam{index}{ext or '.yaml'}", index) for index in range(len(calibration.cameras))]
        else:
            writes = [(base, camera or 0)]
        if target_format == "ros" and camera is not None:
            warnings += [f"cameras[{index}]: ROS camera_info holds one camera (--camera {camera} written); dropped"
                         for index in range(len(calibration.cameras)) if index != camera]

        def finish():
            for target, index in writes:
                save_any(calibration, target, target_format, index, warnings)
            return FileResult(path, True, found, outputs=[t for t, _ in writes],
                              details={"summary": f"{found} -> {target_format}"}, warnings=_once(warnings))

        return Planned([t for t, _ in writes], finish)

    return run_planned(inputs, plan, into_folder)


def _once(lines: list[str]) -> list[str]:
    """``lines`` in order, each once (one ROS file per camera repeats ``imuToOutput``'s line)."""
    return list(dict.fromkeys(lines))


def compose(stereo_path: str, designed_path: str, output: str, reference: int = 0, to: str | None = None) -> FileResult:
    """Per-device intrinsics and camera-to-camera extrinsics + as-designed IMU extrinsics.

    From the per-device calibration (``stereo_path``) come every camera's intrinsics and the
    accurate ``T_ref->k``; from the as-designed one (``designed_path``, e.g. exported from
    CAD) the reference camera's ``imuToCamera`` and ``imuToOutput``. Then, by the manual,
    ``T_IMU->Cam,k = T_ref->k . T_IMU->Cam,ref``.
    """
    def work(_):
        files.check_output(output)
        stereo, _fmt = load_any(stereo_path)
        designed, _fmt2 = load_any(designed_path)
        result = composed(stereo, designed, reference, (os.path.basename(stereo_path), os.path.basename(designed_path)))
        fmt = output_format(output, to)
        save_any(result, output, fmt)
        return FileResult(stereo_path, True, "compose", outputs=[output],
                          details={"summary": f"intrinsics and T_{reference}->k from {stereo_path}, IMU extrinsics from {designed_path}"})

    return run_each([stereo_path], work)[0]


def composed(device: Calibration, designed: Calibration, reference: int = 0,
             names: tuple[str | None, str | None] = ("the device calibration", "the designed calibration")) -> Calibration:
    """``compose``'s calibration: ``device`` with every ``imuToCamera`` from ``designed``'s
    reference camera and ``device``'s ``T_ref->k`` (``T_IMU->Cam,k = T_ref->k . T_IMU->Cam,ref``;
    the reference camera gets ``designed``'s matrix as it is), and ``designed``'s ``imuToOutput``
    when it has one. ``names`` name the two in errors (as their files)."""
    for name, calibration in zip(names, (device, designed)):
        if not 0 <= reference < len(calibration.cameras):
            raise CalibrationError(f"has no camera {reference} to use as the reference", "cameras", name)
    imu_to_reference = designed.cameras[reference].imu_to_camera_matrix
    device_reference = device.cameras[reference].imu_to_camera_matrix
    cameras = []
    for index, camera in enumerate(device.cameras):
        if index == reference:
            matrix = designed.cameras[reference].imu_to_camera
        else:
            reference_to_k = extrinsics.camera_to_camera(device_reference, camera.imu_to_camera_matrix)
            matrix = extrinsics.imu_to_camera_via(reference_to_k, imu_to_reference)
        cameras.append(camera.with_changes(imu_to_camera=matrix))
    changes: dict[str, Any] = {"cameras": cameras}
    if designed.imu_to_output is not None:
        changes["imu_to_output"] = designed.imu_to_output
    return device.with_changes(**changes)


def check(path: str, reference_path: str, indoor: bool = False) -> FileResult:
    """Compare the IMU-to-camera extrinsics of ``path`` with ``reference_path`` against the
    manual's accuracy requirements (1 degree, or 3 indoors; 5 % or 3 mm, whichever is greater),
    and the stereo extrinsic ``T_0->1`` between the two."""
    def work(_):
        calibration, _f = load_any(path)
        reference, _g = load_any(reference_path)
        if len(calibration.cameras) != len(reference.cameras):
            raise CalibrationError(
                f"has {len(calibration.cameras)} cameras, the reference {len(reference.cameras)}", "cameras",
                os.path.basename(path),
            )
        cameras = []
        for index, (camera, ref) in enumerate(zip(calibration.cameras, reference.cameras)):
            err = extrinsics.extrinsic_error(camera.imu_to_camera_matrix, ref.imu_to_camera_matrix, indoor)
            cameras.append({
                "camera": index,
                "rotationErrorDeg": err.rotation_deg,
                "rotationLimitDeg": err.rotation_limit_deg,
                "translationErrorM": err.translation_m,
                "translationLimitM": err.translation_limit_m,
                "ok": err.ok,
            })
        ok = all(c["ok"] for c in cameras)
        text = "; ".join(
            f"cam{c['camera']}: {c['rotationErrorDeg']:.3f} deg (< {c['rotationLimitDeg']:g}), "
            f"{c['translationErrorM'] * 1000:.2f} mm (< {c['translationLimitM'] * 1000:.2f})"
            + ("" if c["ok"] else " OUT OF TOLERANCE")
            for c in cameras
        )
        result = FileResult(path, ok, "check", details={"summary": text, "cameras": cameras, "reference": reference_path})
        if not ok:
            bad = [c["camera"] for c in cameras if not c["ok"]]
            result.error = CalibrationError(f"out of tolerance against {reference_path}: {text}",
                                            f"cameras[{bad[0]}].imuToCamera", os.path.basename(path))
        return result

    return run_each([path], work)[0]


# --------------------------------------------------------------------------------------------
# FRD from a recording (sai-cli calibrate-frd's frame, without its window)


@dataclass(frozen=True)
class GravityFrd:
    """The FRD output frame of a recording: ``imu_to_output`` (origin at the IMU), the forward
    ray it was made from and the rest window's figures."""

    calibration: Calibration  # the recording's, with imuToOutput and imuForward set
    imu_to_output: Any  # (4, 4)
    ray_imu: Any  # (3,) the pixel's ray in IMU coordinates
    rest: Any  # geometry.gravity.Rest
    camera: int
    pixel: tuple[float, float]

    def figures(self) -> dict[str, Any]:
        from .geometry import output_frame, transforms

        rows = self.imu_to_output[:3, :3]
        return {"camera": self.camera, "pixel": list(self.pixel),
                "imu_to_output": self.imu_to_output.tolist(),
                "imu_forward": rows[0].tolist(), "down_imu": rows[2].tolist(), "ray_imu": self.ray_imu.tolist(),
                "ray_to_forward_deg": transforms.angle_between(self.ray_imu, rows[0]),
                **output_frame.frd_to_camera_axes(self.imu_to_output,
                                                  self.calibration.cameras[self.camera].imu_to_camera_matrix),
                "rest": self.rest.to_json()}


def gravity_frd(recording: str, camera: int, pixel: Sequence[float], rest_seconds: float | None = None) -> GravityFrd:
    """``sai-cli calibrate-frd``'s frame from a recording folder (``data.jsonl`` and
    ``calibration.json``): down from the mean accelerometer of the device at rest at the start
    (``geometry.gravity``), forward from the ray of ``pixel`` (x, y; pixel centres at whole
    numbers) of camera ``camera`` through its exact model, made level; the origin at the IMU."""
    import numpy as np

    from .geometry import gravity, output_frame
    from .lenses.camera_models import camera_model_from_json

    folder = os.fspath(recording)
    if not os.path.isdir(folder):
        raise CalibrationError("is not a folder (give the recording's folder, with data.jsonl and calibration.json)",
                               file=folder)
    calibration = document.load(os.path.join(folder, "calibration.json"))
    if isinstance(camera, bool) or not isinstance(camera, int) or not 0 <= camera < len(calibration.cameras):
        raise CalibrationError(f"has no camera {camera!r} (cameras 0 to {len(calibration.cameras) - 1})",
                               "--camera", "calibration.json")
    x, y = (float(v) for v in pixel)
    entry = calibration.cameras[camera]
    model = camera_model_from_json(entry.to_json(), f"cameras[{camera}]")
    if not (np.isfinite([x, y]).all() and -0.5 <= x <= model.width - 0.5 and -0.5 <= y <= model.height - 0.5):
        raise CalibrationError(f"({x:g}, {y:g}) is outside camera {camera}'s {model.width}x{model.height} image",
                               "--pixel")
    ray = model.unproject(np.array([[x, y]]))[0]
    if not np.isfinite(ray).all():
        raise CalibrationError(f"({x:g}, {y:g}) is outside camera {camera}'s valid region "
                               f"({model.describe_valid_region()}): it has no ray", "--pixel")
    rest = gravity.rest_down(os.path.join(folder, "data.jsonl"),
                             gravity.DEFAULT_REST_SECONDS if rest_seconds is None else rest_seconds)
    ray_imu = entry.imu_to_camera_matrix[:3, :3].T @ ray
    imu_to_output = output_frame.frd_from_down_forward(rest.down, ray_imu, path="--pixel")
    extra = dict(calibration.extra, imuForward=imu_to_output[0, :3].tolist())  # as calibrate-frd writes it
    calibration = calibration.with_changes(imu_to_output=imu_to_output, extra=extra)
    return GravityFrd(calibration, imu_to_output, ray_imu, rest, camera, (x, y))


def frd(recording: str, camera: int, pixel: Sequence[float], output: str, rest_seconds: float | None = None) -> FileResult:
    """``calibration frd``: the recording's calibration.json with the FRD ``imuToOutput`` of
    ``gravity_frd`` (and ``imuForward``), written to ``output``; every other value as the
    recording's file spelled it."""
    def work(_):
        files.check_output(output, (".json",))
        result = gravity_frd(recording, camera, pixel, rest_seconds)
        source = os.path.join(os.fspath(recording), "calibration.json")
        json_text.dump(result.calibration, output, keep_text=read_input(source).decode("utf-8-sig"))
        figures = result.figures()
        summary = (f"FRD from gravity and camera {camera}'s pixel ({pixel[0]:g}, {pixel[1]:g}): forward "
                   f"{figures['forward_to_camera_z_deg']:.3f} deg from the camera's Z, down "
                   f"{figures['down_to_camera_y_deg']:.3f} deg from its Y; origin at the IMU")
        return FileResult(os.fspath(recording), True, "recording", outputs=[output],
                          details={"summary": summary, **figures})

    result = run_each([recording], work)[0]
    if not result.ok and result.error and result.error.file in ("data.jsonl", "calibration.json"):
        result.path = os.path.join(os.fspath(recording), result.error.file)  # the line names the file that failed
    return result
