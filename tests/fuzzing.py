"""Seeded mutation fuzzing of every reader: calibration.json, Kalibr camchain, ROS camera_info,
OpenCV stereo YAML and Kalibr targets.

Each input must either be refused with a ``CalibrationError`` or be accepted and round-trip
(written again, read again, same values), within a time limit. Used by tests/calibration/test_fuzz.py
(a few thousand inputs per run) and runnable on its own for longer runs:

    .venv/bin/python tests/fuzzing.py --json 20000 --yaml 5000 --seed 7
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import os
import random
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from addon.calibration import document, json_text  # noqa: E402
from addon.errors import CalibrationError  # noqa: E402
from addon.calibration.formats import kalibr, kalibr_target, opencv_stereo, ros_camera_info  # noqa: E402
from addon.lenses.camera_models import camera_model_from_json  # noqa: E402

DATA = ROOT / "tests" / "data" / "formats"
EXAMPLE = ROOT / "examples" / "calibration.json"

#: YAML inputs: (reader, writer back to text or None, seed file)
YAML_READERS = {
    "kalibr": (kalibr.read_kalibr, kalibr.write_kalibr, ["euroc_kalibr_imucam_chain_openvins.yaml", "kalibr_wiki_chain.yaml",
                                                         "tumvi_512_kalibr_imucam_chain_openvins.yaml", "kalibr_camchain_camera.yaml",
                                                         "euroc_camchain-imucam_msckf_vio.yaml"]),
    "ros": (ros_camera_info.read_ros_camera_info, None, ["euroc_cam0_camera_info.yaml"]),
    "opencv": (opencv_stereo.read_opencv_stereo, None, ["euroc_stereo_opencv.yaml"]),
    "target": (kalibr_target.read_kalibr_target, kalibr_target.write_kalibr_target, ["april_6x6_80x80cm.yaml"]),
}

#: values a structural mutation puts somewhere
HOSTILE_VALUES = [
    None, True, False, 0, -0.0, 1, -1, 2**31, 2**63, 10**400, 1e308, 5e-324, "", "x", "1280", "\ud800",
    [], {}, [0, 0, 0, 1], [[1, 0, 0, 0]] * 4, {"a": 1}, 1.5, -1e-300, "kannala-brandt4", "omnidir", "doublesphere", "eucm",
    "pinhole", [0.1] * 18, [0.0] * 14, 65537, 4, 3, 1, "\u0660",
]

#: text fragments a text mutation splices in
HOSTILE_TEXT = [
    "NaN", "Infinity", "-Infinity", "1e999", "9" * 400, "9" * 5000, "[" * 2000, "{" * 50, "\\ud800", "\\udfff",
    '"', "\\", ",", ":", "}", "]", "\x00", "\u2028", "-0", "0x10", "1_000", "!!int 1.5", "!!bool maybe",
    "!!timestamp 2001-13-45", "!!binary ===", "!!float abc", "&a [*a]", "*a", "&x", "!!python/object:os.system ls",
    "!!opencv-matrix", "%YAML:1.0\n", "cam01:", "cam\u0661:", "? [1]\n", "- ", "\t", "~", "<<: *a",
    "!!set {a}", "!!omap [a: 1]", "1e-05", ".inf", ".nan", "0o17", "  ", "\n", "#", "'", "|", ">",
]


@dataclass
class Report:
    inputs: int = 0
    refused: int = 0
    accepted: int = 0
    crashes: list = field(default_factory=list)
    slow: list = field(default_factory=list)
    mismatches: list = field(default_factory=list)
    unexpected_messages: list = field(default_factory=list)
    #: how many inputs of each kind of mutation were tried ("yaml-combined", "yaml-flow", ...)
    kinds: dict = field(default_factory=dict)


class _TimeLimit(Exception):
    pass


def _alarm(_signum, _frame):
    raise _TimeLimit()


class TookTooLong(AssertionError):
    """A call ran over its time limit: a hang fails its test instead of stalling the suite."""


@contextlib.contextmanager
def time_limit(seconds: float):
    """Interrupt the body (SIGALRM) once it has run ``seconds``, raising ``TookTooLong``."""
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except _TimeLimit:
        raise TookTooLong(f"still running after {seconds} s") from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def mutate_structure(doc, rng: random.Random):
    """Replace, delete, duplicate or deepen one value somewhere in a JSON-like document."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.randint(1, 3)):
        containers = [doc]
        target = doc
        while isinstance(target, (dict, list)) and target and rng.random() < 0.75:
            key = rng.choice(list(target)) if isinstance(target, dict) else rng.randrange(len(target))
            if not isinstance(target[key], (dict, list)):
                break
            target = target[key]
            containers.append(target)
        target = rng.choice(containers)
        if not target:
            continue
        key = rng.choice(list(target)) if isinstance(target, dict) else rng.randrange(len(target))
        action = rng.random()
        if action < 0.55:
            target[key] = copy.deepcopy(rng.choice(HOSTILE_VALUES))
        elif action < 0.7:
            del target[key]
        elif action < 0.8 and isinstance(target, dict):
            target[f"unknown{rng.randrange(100)}"] = copy.deepcopy(rng.choice(HOSTILE_VALUES))
        elif action < 0.9:
            deep = copy.deepcopy(rng.choice(HOSTILE_VALUES))
            for _ in range(rng.choice((2, 10, 60))):
                deep = [deep]
            target[key] = deep
        elif isinstance(target, list):
            target.append(copy.deepcopy(target[key]))
    return doc


def mutate_text(text: str, rng: random.Random) -> str:
    """Splice, delete, duplicate or flip characters of a file's text."""
    for _ in range(rng.randint(1, 4)):
        position = rng.randrange(len(text) + 1) if text else 0
        action = rng.random()
        if action < 0.45:
            text = text[:position] + rng.choice(HOSTILE_TEXT) + text[position:]
        elif action < 0.65:
            text = text[:position] + text[position + rng.randint(1, 40):]
        elif action < 0.8:
            start = rng.randrange(len(text) + 1) if text else 0
            text = text[:position] + text[start:start + rng.randint(1, 200)] + text[position:]
        elif action < 0.9 and text:
            index = rng.randrange(len(text))
            text = text[:index] + rng.choice('",:[]{}09e-') + text[index + 1:]
        else:
            text = text[:position] + chr(rng.randrange(0x20, 0x3000)) + text[position:]
    return text


#: YAML values that cannot be made (each alone is refused with its YAML path)
BAD_YAML_VALUES = ["!!int 1.5", "!!bool maybe", "!!timestamp 2001-13-45", "!!float abc", "!!binary ===", "!!int 0x"]


def alias_bomb(levels: int) -> str:
    """Aliases of aliases: ``levels`` lines that stand for 10**levels values."""
    return "".join(f"bomb{i}: &bomb{i} [" + ", ".join([f"*bomb{i - 1}"] * 10) + "]\n" if i
                   else "bomb0: &bomb0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n" for i in range(levels))


def mutate_yaml_combined(text: str, rng: random.Random) -> str:
    """A value that cannot be made or a key given twice, together with an alias cycle, an alias
    bomb or another key twice: each alone is refused quickly; together the search for the error's
    YAML path walked the alias graph (it hung)."""
    lines = text.split("\n")
    keyed = [i for i, line in enumerate(lines) if ":" in line and not line.lstrip().startswith(("#", "%", "-"))]
    if rng.random() < 0.5 and keyed:  # a bad value in place of a key's value
        i = rng.choice(keyed)
        key = lines[i].split(":", 1)[0]
        lines[i] = f"{key}: {rng.choice(BAD_YAML_VALUES)}"
    elif keyed:  # a key twice in its mapping
        i = rng.choice(keyed)
        lines.insert(i + 1, lines[i])
    companion = rng.random()
    if companion < 0.4:
        extra = rng.choice(["loop: &L [*L]", "loop: &L {a: *L}", "loop: &L [[*L]]", "loop: !!pairs [a: &L [*L]]"])
    elif companion < 0.8:
        extra = alias_bomb(rng.choice((3, 6, 8, 10)))
    else:
        extra = "dup: 1\ndup: 2"
    position = rng.choice([len(lines)] + [i for i, line in enumerate(lines) if line and not line[0].isspace()])
    lines.insert(position, extra.rstrip("\n"))
    return "\n".join(lines) + "\n"


def flow_style(text: str) -> str | None:
    """The same YAML document written in flow style (``{cam0: {...}}``), or None when PyYAML
    cannot write it (OpenCV's ``!!opencv-matrix``)."""
    import yaml

    try:
        return yaml.safe_dump(yaml.safe_load(text.replace("%YAML:1.0", "", 1)), default_flow_style=True, width=100)
    except yaml.YAMLError:
        return None


def _check(report: Report, label: str, attempt, time_limit: float) -> None:
    report.inputs += 1
    signal.signal(signal.SIGALRM, _alarm)
    start = time.perf_counter()
    signal.setitimer(signal.ITIMER_REAL, time_limit)
    try:
        attempt()
        report.accepted += 1
    except CalibrationError as err:
        report.refused += 1
        if "internal error" in err.message:
            report.unexpected_messages.append((label, str(err)))
    except _TimeLimit:
        report.slow.append((label, time_limit))
    except _Mismatch as err:
        report.mismatches.append((label, str(err)))
    except BaseException as err:  # noqa: BLE001  (what the fuzzer is for)
        report.crashes.append((label, f"{type(err).__name__}: {str(err)[:200]}", traceback.format_exc(limit=-3)))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    elapsed = time.perf_counter() - start
    if elapsed > time_limit and not any(s[0] == label for s in report.slow):
        report.slow.append((label, elapsed))


class _Mismatch(Exception):
    pass


def _json_round_trip(text: str) -> None:
    calibration = document.loads(text, file="fuzz.json")
    written = json_text.dumps(calibration).encode("utf-8")  # as a file holds it
    again = document.loads(written, file="fuzz-again.json")
    if not document.same_values(calibration.to_json(), again.to_json()):
        raise _Mismatch("written and read again, the values differ")
    _closed_form_lenses(calibration)


def _closed_form_lenses(calibration) -> None:
    """The Double Sphere and EUCM cameras of an accepted document: their lens refuses bad
    coefficients with a CalibrationError, or projects and unprojects (NaN outside its region)."""
    for index, camera in enumerate(calibration.cameras):
        if camera.model not in ("doublesphere", "eucm"):
            continue
        try:
            lens = camera_model_from_json(camera.to_json(), f"cameras[{index}]")
        except CalibrationError:
            continue
        pixels = lens.project(np.array([[0.0, 0.0, 1.0], [1.0, -2.0, 0.5], [0.3, 0.1, -1.0], [0.0, 0.0, 0.0]]))
        lens.unproject(np.nan_to_num(pixels, nan=0.0))


def _yaml_round_trip(reader, writer):
    def attempt(text: str) -> None:
        value = reader(text, file="fuzz.yaml")
        if writer is None:
            return
        if isinstance(value, dict):
            document.parse_calibration(value)
        try:
            written = writer(value)
        except CalibrationError:
            return  # a value this format cannot hold is refused on writing: fine
        again = reader(written.encode("utf-8"), file="fuzz-again.yaml")
        if isinstance(value, dict):
            same = document.same_values(document.parse_calibration(value).to_json(), document.parse_calibration(again).to_json())
        else:
            same = value == again
        if not same:
            raise _Mismatch("written and read again, the values differ")
    return attempt


def unified_example() -> dict:
    """The manual's example with its cameras as the calibrator's Double Sphere and EUCM."""
    doc = json.loads(EXAMPLE.read_text())
    doc["cameras"][0].update(model="doublesphere", distortionCoefficients=[-0.2114829, 0.5923458])
    doc["cameras"][1].update(model="eucm", distortionCoefficients=[0.6248751, 1.0431256])
    return doc


def inputs(json_count: int, yaml_count: int, seed: int):
    """The inputs of a seeded run, in order: ``(kind, label, text, reader, writer)`` with kind
    ``json`` or a YAML mutation's (``yaml-combined``, ``yaml-text-flow``, ...); reader and writer
    are None for JSON."""
    rng = random.Random(seed)
    bases = [json.loads(EXAMPLE.read_text()), unified_example()]
    texts = [EXAMPLE.read_text(), json.dumps(bases[1], indent=2)]
    for i in range(json_count):
        if rng.random() < 0.5:
            try:
                text = json.dumps(mutate_structure(bases[i % 2], rng), ensure_ascii=rng.random() < 0.5)
            except (ValueError, RecursionError):
                continue
        else:
            text = mutate_text(rng.choice(texts), rng)
        yield "json", f"json#{i}", text, None, None
    yaml_seeds = [(name, reader, writer, (DATA / f).read_text()) for name, (reader, writer, files) in YAML_READERS.items() for f in files]
    yaml_seeds += [(name, reader, writer, flow) for name, reader, writer, text in yaml_seeds
                   for flow in [flow_style(text)] if flow is not None]
    for i in range(yaml_count):
        name, reader, writer, text = rng.choice(yaml_seeds)
        flow = text.startswith("{")
        roll = rng.random()
        if roll < 0.25:
            kind, text = "yaml-combined", mutate_yaml_combined(text, rng)
        elif roll < 0.3:
            kind = "yaml-seed"  # as it is: a flow-style one must be accepted and round-trip
        else:
            kind, text = "yaml-text", mutate_text(text, rng)
        kind += "-flow" if flow else ""
        yield kind, f"{kind}-{name}#{i}", text, reader, writer


def run(json_count: int, yaml_count: int, seed: int, time_limit: float = 5.0, fixed=()) -> Report:
    report = Report()
    for label, text in fixed:
        _check(report, label, lambda text=text: _json_round_trip(text), time_limit)
    for kind, label, text, reader, writer in inputs(json_count, yaml_count, seed):
        if reader is None:
            _check(report, label, lambda text=text: _json_round_trip(text), time_limit)
            continue
        report.kinds[kind] = report.kinds.get(kind, 0) + 1
        _check(report, label, lambda text=text, r=reader, w=writer: _yaml_round_trip(r, w)(text), time_limit)
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", type=int, default=2000)
    parser.add_argument("--yaml", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    report = run(args.json, args.yaml, args.seed)
    print(f"{report.inputs} inputs in {time.perf_counter() - start:.1f} s: {report.refused} refused, {report.accepted} accepted, "
          f"{len(report.crashes)} crashes, {len(report.slow)} over the time limit, {len(report.mismatches)} round-trip mismatches")
    print("  YAML inputs by kind: " + ", ".join(f"{kind} {count}" for kind, count in sorted(report.kinds.items())))
    kinds: dict[str, list] = {}
    for label, what, trace in report.crashes:
        kinds.setdefault(what.split(":")[0] + " " + trace.strip().splitlines()[-3].strip()[:120], []).append(label)
    for kind, labels in sorted(kinds.items(), key=lambda kv: -len(kv[1])):
        print(f"  {len(labels):5d} x {kind}  (e.g. {labels[0]})")
    for item in report.slow[:10] + report.mismatches[:10] + report.unexpected_messages[:10]:
        print("  ", item)
    return 0 if not (report.crashes or report.slow or report.mismatches) else 1


if __name__ == "__main__":
    sys.exit(main())
