"""The text of calibration.json as written: ``dumps`` (deterministic), ``dump`` (validated, atomic).

``dump(..., keep_text=...)`` writes a calibration again in the text of the file it came from:
every value that did not change keeps its original spelling (``1e-05``, ``0.10``, ``-0``),
spacing and line breaks, and only what changed is written anew. A calibration kept in git then shows a diff only where something
changed.

``dumps_keeping(original_text, data)`` walks the original text's values beside the new data:
an unchanged value is copied as it was; an object with the same keys in the same order, or a
list of the same length, keeps its own text and has only its changed members replaced; anything
else is written as ``dumps`` writes it, indented for where it stands.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any
import math
import os
import numpy as np

from . import document
from ..errors import CalibrationError
from .files import write_text_atomic
from .document import Calibration, _python_number, parse_calibration

_WHITESPACE = re.compile(r"[ \t\n\r]*")
_NUMBER = re.compile(r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?")
_STRING = re.compile(r'"(?:[^"\\\x00-\x1f]|\\.)*"')


@dataclass
class _Node:
    """A value of the original text: where it is, and its members."""

    start: int
    end: int
    keys: list[str] = field(default_factory=list)  # objects
    members: list["_Node"] = field(default_factory=list)  # object values or list items
    kind: str = "scalar"  # "object", "list" or "scalar"


class _Parser:
    """Positions of every value of a JSON text that ``document.loads`` has already accepted."""

    def __init__(self, text: str):
        self.text = text

    def skip(self, position: int) -> int:
        return _WHITESPACE.match(self.text, position).end()

    def value(self, position: int, depth: int = 0) -> _Node:
        if depth > document.MAX_DEPTH:
            raise ValueError("too deep")
        position = self.skip(position)
        char = self.text[position]
        if char == "{":
            node = _Node(position, position, kind="object")
            position = self.skip(position + 1)
            if self.text[position] != "}":
                while True:
                    key = _STRING.match(self.text, position)
                    node.keys.append(json.loads(key.group()))
                    position = self.skip(key.end())
                    assert self.text[position] == ":"
                    member = self.value(position + 1, depth + 1)
                    node.members.append(member)
                    position = self.skip(member.end)
                    if self.text[position] == "}":
                        break
                    assert self.text[position] == ","
                    position = self.skip(position + 1)
            node.end = position + 1
            return node
        if char == "[":
            node = _Node(position, position, kind="list")
            position = self.skip(position + 1)
            if self.text[position] != "]":
                while True:
                    member = self.value(position, depth + 1)
                    node.members.append(member)
                    position = self.skip(member.end)
                    if self.text[position] == "]":
                        break
                    assert self.text[position] == ","
                    position = self.skip(position + 1)
            node.end = position + 1
            return node
        if char == '"':
            return _Node(position, _STRING.match(self.text, position).end())
        for literal in ("true", "false", "null"):
            if self.text.startswith(literal, position):
                return _Node(position, position + len(literal))
        number = _NUMBER.match(self.text, position)
        if number is None or number.end() == position:
            raise ValueError(f"unexpected {char!r} at {position}")
        return _Node(position, number.end())


def _indent_of(text: str, position: int) -> int:
    """The depth (in two-space steps, as ``document.dumps`` indents) of the line holding ``position``."""
    line_start = text.rfind("\n", 0, position) + 1
    spaces = len(text[line_start:position]) - len(text[line_start:position].lstrip(" "))
    return spaces // 2


def _render(text: str, node: _Node, old: Any, new: Any) -> str:
    if document.same_values(old, new):
        return text[node.start:node.end]
    if node.kind == "object" and isinstance(new, dict) and list(new) == node.keys:
        members = [(m, old[k], new[k]) for m, k in zip(node.members, node.keys)]
    elif node.kind == "list" and isinstance(new, list) and len(new) == len(node.members):
        members = [(m, o, n) for m, o, n in zip(node.members, old, new)]
    else:
        return encode_value(new, _indent_of(text, node.start))
    out, cursor = [], node.start
    for member, old_value, new_value in members:
        out.append(text[cursor:member.start])
        out.append(_render(text, member, old_value, new_value))
        cursor = member.end
    out.append(text[cursor:node.end])
    return "".join(out)


def dumps_keeping(original_text: str, data: dict) -> str:
    """``data`` as JSON text in the layout and spelling of ``original_text`` wherever its values
    are unchanged. The result always reads back as exactly ``data``; if ``original_text`` is not
    a JSON text this module can follow, it is ``document.dumps(data)``."""
    try:
        original = json.loads(original_text, parse_int=document.parse_json_int)
        tree = _Parser(original_text).value(0)
        text = original_text[:tree.start] + _render(original_text, tree, original, data) + original_text[tree.end:]
    except (ValueError, AssertionError, AttributeError, IndexError, RecursionError):
        return dumps(data)
    try:
        same = document.same_values(json.loads(text, parse_int=document.parse_json_int), data)
    except ValueError:
        same = False
    return text if same else dumps(data)


# --------------------------------------------------------------------------------------------
# writing


def dumps(calibration: Calibration | dict) -> str:
    """Deterministic JSON text: two-space indent, number lists (matrix rows) on one line.

    Floats are written with ``repr``, the shortest text that parses back to the same double.
    """
    data = calibration.to_json() if isinstance(calibration, Calibration) else calibration
    return _encode(data, 0) + "\n"


def _encode(value: Any, depth: int) -> str:
    pad = "  " * (depth + 1)
    end = "  " * depth
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f"{pad}{json.dumps(str(k), ensure_ascii=False)}: {_encode(v, depth + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + end + "}"
    if isinstance(value, (list, tuple)):
        if not value:
            return "[]"
        if all(_is_scalar(v) for v in value):
            return "[" + ", ".join(_encode(v, depth + 1) for v in value) + "]"
        return "[\n" + ",\n".join(pad + _encode(v, depth + 1) for v in value) + "\n" + end + "]"
    if isinstance(value, float):
        if not math.isfinite(value):
            raise CalibrationError(f"cannot write the non-finite number {value!r}")
        return repr(value)
    if isinstance(value, (np.floating, np.integer)):
        return _encode(_python_number(value), depth)
    return json.dumps(value, ensure_ascii=False)


def encode_value(value: Any, depth: int = 0) -> str:
    """One JSON value as ``dumps`` writes it, indented for ``depth`` levels of nesting."""
    return _encode(value, depth)


def _is_scalar(value: Any) -> bool:
    return not isinstance(value, (dict, list, tuple))


def dump(calibration: Calibration | dict, path: str | os.PathLike, keep_text: str | None = None) -> None:
    """Validate and write atomically; an existing file is only replaced by a complete new one.

    ``keep_text``: the text of the file the calibration came from; every value that did not
    change is then written as it was spelled there, with its spacing (``json_text``)."""
    write_text_atomic(path, validated_text(calibration, keep_text))


def validated_text(calibration: Calibration | dict, keep_text: str | None = None) -> str:
    """The text ``dump`` writes: validated first (never a document we would not read back),
    then ``dumps_keeping(keep_text, ...)`` when ``keep_text`` is given, else ``dumps``."""
    data = calibration.to_json() if isinstance(calibration, Calibration) else calibration
    parse_calibration(data)
    if keep_text:
        return dumps_keeping(keep_text, data)
    return dumps(data)
