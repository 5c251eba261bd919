"""The plain block YAML reader (addon/calibration/formats/plain_yaml.py) against PyYAML.

``read_plain`` either gives what ``yaml.load`` with the project's loader gives (same types, the
same float bits) or declines (None, and PyYAML reads the text as before). Compared here on
tricky scalars, on every YAML file of tests/data and examples/, on every YAML input of the
seeded fuzz run of test_fuzz.py, and on random documents near the subset; ``parse_yaml`` is
compared with and without the plain path, errors included."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import pytest
import yaml

import fuzzing
from addon.calibration.formats import common, plain_yaml
from addon.errors import CalibrationError

ROOT = Path(__file__).resolve().parents[2]

#: scalars whose reading depends on YAML 1.1's resolver and PyYAML's constructor
TRICKY_SCALARS = [
    "0", "-0", "+0", "00", "017", "0o17", "0x1f", "0X1F", "0b101", "1_000", "1__0", "_1", "1_", "190:20:30", "1:30",
    "12", "-12", "+12", "9" * 19, "9" * 40, "9" * 400, "9" * 5000, "1.5", "-1.5", "+1.5", ".5", "-.5", "+.5", "5.", "-5.",
    "0.", "-0.0", "+0.0", "0.0", "1e3", "1E3", "1e+3", "1e-3", "-1e3", "+1e3", "1.0e-05", "1.0E+05", "1.e5", ".5e3",
    "1e400", "-1e400", "1.0e400", "4.9e-324", "2.2250738585072014e-308", "0.1", "689.9600212721717", "1.2.3",
    "1.5e", "e5", "1.2e3.4", "1:30.5", "1_0.5", "1.5_5", ".inf", "-.inf", "+.inf", ".Inf", ".INF", ".nan", ".NaN",
    "-.nan", "inf", "nan", "yes", "Yes", "YES", "no", "No", "NO", "on", "On", "off", "OFF", "y", "n", "Y", "N", "true",
    "True", "TRUE", "tRue", "false", "False", "null", "Null", "NULL", "nUll", "none", "None", "~", "2001-12-14",
    "2001-12-14t21:59:43.10-05:00", "2001-13-45", "/cam0/image_raw", "a/b", ".", "..", "...", "+", "a-b", "-a",
    "--a", "-", "=", "<<", "a.b", "pinhole", "radtan", "kannala-brandt4", "cam0", "T_cn_cnm1", "x" * 2000,
]

#: those of them the plain path reads itself (the others go to PyYAML)
READ_BY_THE_PLAIN_PATH = {
    "0", "-0", "+0", "12", "-12", "+12", "9" * 19, "9" * 40, "1.5", "-1.5", "+1.5", ".5", "-.5", "+.5", "5.", "-5.", "0.",
    "-0.0", "0.0", "1e3", "1E3", "1e+3", "1e-3", "-1e3", "1.0e-05", "1.0E+05", "1.e5", ".5e3", "1e400", "4.9e-324",
    "2.2250738585072014e-308", "0.1", "689.9600212721717", "1.2.3", "1.5e", "e5", "inf", "nan", "yes", "No", "on", "OFF",
    "y", "n", "true", "True", "TRUE", "tRue", "false", "null", "Null", "nUll", "none", "/cam0/image_raw", "a/b", ".",
    "..", "+", "a-b", "-a", "a.b", "pinhole", "radtan", "kannala-brandt4", "cam0", "T_cn_cnm1", "x" * 2000,
}

KEYS = ["a", "cam0", "true", "null", "on", "y", "No", "_a", "a1", "1", "1.5", "x" * 200, "x" * 1100, "<<", "="]


def typed(value):
    """``value`` with every type spelled out and floats as their bits, for an exact comparison."""
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    if isinstance(value, dict):
        return ("dict", [(typed(k), typed(v)) for k, v in value.items()])
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, [typed(v) for v in value])
    return (type(value).__name__, value)


def pyyaml(text: str):
    """What ``yaml.load`` with the project's loader gives, or the exception it raises."""
    try:
        return typed(yaml.load(text, Loader=common._Loader))
    except Exception as err:  # noqa: BLE001  (refused, recursion, anything: it must not be accepted below)
        return err


def assert_same_as_pyyaml(text: str) -> bool:
    """Whether ``read_plain`` read ``text`` (if it did, it must equal PyYAML's reading)."""
    plain = plain_yaml.read_plain(text, common._Loader)
    if plain is None:
        return False
    reference = pyyaml(text)
    assert not isinstance(reference, Exception), (text[:300], reference)
    assert typed(plain) == reference, text[:300]
    return True


def parse_outcome(text: str, monkeypatch, plain: bool):
    """``parse_yaml``'s value or error message, with or without the plain path."""
    if not plain:
        monkeypatch.setattr(plain_yaml, "read_plain", lambda text, loader: None)
    try:
        return typed(common.parse_yaml(text, "t.yaml"))
    except CalibrationError as err:
        return "refused: " + str(err)
    finally:
        monkeypatch.undo()


@pytest.mark.parametrize("scalar", TRICKY_SCALARS)
def test_a_scalar_reads_as_pyyaml_reads_it(scalar):
    read = [assert_same_as_pyyaml(text) for text in (
        f"k: {scalar}\n", f"k: [{scalar}]\n", f"k: [1.5, {scalar}, 2.5]\n", f"k:\n- {scalar}\n",
        f"k: {scalar} # note\n", f"k:\n  j: {scalar}\n")]
    if scalar in READ_BY_THE_PLAIN_PATH:
        assert all(read), f"{scalar!r} should be read by the plain path"


@pytest.mark.parametrize("key", KEYS)
def test_a_key_reads_as_pyyaml_reads_it(key):
    for text in (f"{key}: 1\n", f"{key}:\n  a: 1\n", f"a: 1\n{key}: 2\n"):
        assert_same_as_pyyaml(text)


def yaml_files():
    return sorted(p for folder in (ROOT / "tests" / "data", ROOT / "examples") for p in folder.rglob("*")
                  if p.suffix in (".yaml", ".yml"))


def test_every_yaml_file_of_the_project_reads_the_same(monkeypatch):
    files = yaml_files()
    assert len(files) >= 8
    read = 0
    for path in files:
        text = path.read_text()
        read += assert_same_as_pyyaml(common._blank_opencv_directive(text))
        assert parse_outcome(text, monkeypatch, True) == parse_outcome(text, monkeypatch, False), path
    assert read >= 4  # the Kalibr chains at least


def test_every_yaml_input_of_the_seeded_fuzz_run_reads_the_same(monkeypatch):
    """The 1,500 YAML inputs of test_fuzz.py's run: the same value or the same refusal."""
    read = compared = 0
    for kind, label, text, reader, _writer in fuzzing.inputs(2500, 1500, 20261213):
        if reader is None:
            continue
        compared += 1
        read += assert_same_as_pyyaml(common._blank_opencv_directive(text))
        assert parse_outcome(text, monkeypatch, True) == parse_outcome(text, monkeypatch, False), label
    assert compared == 1500 and read > 40  # most mutations leave the subset (a quote, a tag, a tab ...)


def random_document(rng: random.Random) -> str:
    """A small document of lines near the plain subset: odd indents, keys, separators, comments,
    list items, flow lists with odd spacing, tricky scalars."""
    indents = [0] * 8 + [1, 2, 2, 2, 3, 4, 4]
    scalars = TRICKY_SCALARS[:-1] + ["1.5", "-0.25", "1280", "pinhole"] * 6
    lines = []
    for _ in range(rng.randint(1, 8)):
        indent = " " * rng.choice(indents)
        roll = rng.random()
        if roll < 0.45:
            separator = rng.choice([": "] * 8 + [":  ", ":", " : ", ":\t"])
            value = "" if rng.random() < 0.3 else rng.choice(scalars)
            if rng.random() < 0.25:
                value = "[" + rng.choice([", ", ",", " ,", " , "]).join(rng.sample(scalars, rng.randint(0, 4))) + "]"
            lines.append(indent + rng.choice(KEYS[:12]) + (separator.rstrip() if not value else separator) + value)
        elif roll < 0.7:
            item = rng.choice(scalars) if rng.random() < 0.5 else "[" + ", ".join(rng.sample(scalars, rng.randint(0, 4))) + "]"
            lines.append(indent + rng.choice(["- ", "-  ", "-"]) + item)
        elif roll < 0.85:
            lines.append(indent + rng.choice(["# c", "#", "", "# c", "#", "", "---", "...", "x", "a: b: c", "- a: 1", "[1, 2]"]))
        else:
            lines.append(indent + rng.choice(KEYS[:6]) + ":" + rng.choice([" #c", "#c", " 1 #c", " 1#c", " [1, 2] # c"]))
    return "\n".join(lines) + rng.choice(["\n", "", "\n\n", "\n# end\n"])


def test_random_documents_near_the_subset_read_as_pyyaml_reads_them():
    rng = random.Random(18)
    read = sum(assert_same_as_pyyaml(random_document(rng)) for _ in range(6000))
    assert read > 100  # a share (142) is inside the subset is inside the subset, so the comparison means something
