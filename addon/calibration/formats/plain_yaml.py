"""The plain block YAML that Kalibr and this project write, read in one pass of regular
expressions instead of PyYAML's constructor (which was two thirds of a Kalibr file's read).

Only a strict subset is read here: printable ASCII lines of ``key: value``, ``key:`` opening a
nested mapping or a ``- `` list, list items and one-line flow lists (``[1.5, 2]``) of plain
scalars, comments and blank lines. Anything else (quotes, tags, anchors, flow mappings,
multi-line scalars, a duplicate key, a scalar whose value is not read the common way, an odd
indentation) returns None and the caller reads the text with PyYAML as before, so this path
only decides how fast a file is read, never what it means or whether it is refused.

Scalars are resolved with the loader's own implicit resolvers (the same regular expressions,
in the same order, that PyYAML's resolver tries) and made the way PyYAML's SafeConstructor
makes them; its rarer spellings (``1_000``, ``0x1f``, ``1:30``, ``.inf``, dates) are left to
PyYAML. ``tests/test_plain_yaml.py`` compares both readers on tricky scalars and documents.
"""

from __future__ import annotations

import re

import yaml

_STR = "tag:yaml.org,2002:str"
_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
_BOOL = "tag:yaml.org,2002:bool"
_NULL = "tag:yaml.org,2002:null"

#: the whole text: printable ASCII and line feeds (no tab, CR, NEL or control character,
#: each of which YAML treats specially)
_TEXT = re.compile(r"[ -~\n]*")

#: a plain scalar that means the same in block and flow context: none of YAML's indicators
#: (``: # , [ ] { } & * ! | > ' " % @ ` ~``) and no space; a ``-`` only as a sign
_SCALAR = r"(?:[A-Za-z0-9_./+]|-[A-Za-z0-9_./+])[A-Za-z0-9_./+-]*"
_FLOW = rf"\[ *(?:{_SCALAR}(?: *, *{_SCALAR})*)? *\]"
_VALUE = rf"{_SCALAR}|{_FLOW}"
_END = r"(?: +#.*| *)"  # a comment needs a space before its '#'

#: one line: its indent, then ``key:`` (with a value or none), or ``- value``, or nothing
#: (a blank or comment line); a key is short (libyaml refuses a key of over 1024 characters)
_LINE = re.compile(rf" *(?:([A-Za-z_][A-Za-z0-9_]{{0,127}}):(?: +({_VALUE}))?{_END}|- +({_VALUE}){_END}|#.*|)")
_FLOW_ITEM = re.compile(_SCALAR)

#: the values made here as PyYAML makes them: a whole number without leading zeros or ``_``
#: (short enough for ``int()``), a decimal or exponent float without ``_`` or ``:``
_INT_TEXT = re.compile(r"[-+]?(?:0|[1-9][0-9]{0,300})")
_FLOAT_TEXT = re.compile(r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")

_BOOL_VALUES = yaml.constructor.SafeConstructor.bool_values

#: a flow list of decimals (``[-0.0075, 1.0e-05]``, most of a calibration's numbers), made in
#: one step: each item is a float to PyYAML's resolver, whose first regular expression for a
#: text opening with a digit or ``-`` has ``[-+]?[0-9][0-9_]*\.[0-9_]*([eE][-+][0-9]+)?`` as
#: its first alternative (checked by ``_decimals_resolve_as_floats``)
_DECIMAL = r"-?[0-9]+\.[0-9]+(?:[eE][-+][0-9]+)?"
_DECIMALS = re.compile(rf"\[ *{_DECIMAL}(?: *, *{_DECIMAL})* *\]")
_FLOAT_FIRST_ALTERNATIVE = r"^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+][0-9]+)?" + "\n"

#: how deep the mappings and lists read here may nest (a Kalibr file: 3); deeper ones go to
#: PyYAML, whose path bounds and reports the depth
MAX_PLAIN_DEPTH = 20


#: the longest text tried here: a calibration has a few kB; a longer text (a hostile one of up
#: to 16 MiB) goes to PyYAML alone, so that declining late never reads a big text twice
MAX_PLAIN_TEXT = 256 * 1024


class _NotPlain(Exception):
    """The text is outside the subset: PyYAML reads it."""


def read_plain(text: str, loader) -> dict | None:
    """The mapping ``yaml.load(text, Loader=loader)`` gives, when ``text`` is plain block YAML
    and every scalar of it is made the common way; else None (then PyYAML reads the text)."""
    if len(text) > MAX_PLAIN_TEXT or not _TEXT.fullmatch(text):
        return None
    resolvers = loader.yaml_implicit_resolvers
    if resolvers.get(None) or loader.yaml_path_resolvers:
        return None  # resolution would depend on more than the scalar's text
    lines = []
    for line in text.split("\n"):
        match = _LINE.fullmatch(line)
        if match is None:
            return None
        key, value, item = match.groups()
        if key is not None or item is not None:
            lines.append((len(line) - len(line.lstrip(" ")), key, value if key is not None else item))
    if not lines or lines[0][1] is None:
        return None
    try:
        reader = _Reader(lines, resolvers)
        data = reader.mapping(lines[0][0], 1)
    except _NotPlain:
        return None
    if reader.at != len(lines):
        return None
    return data


class _Reader:
    """Walks the content lines ``(indent, key or None, value text or None)`` once."""

    def __init__(self, lines: list, resolvers: dict):
        self.lines = lines
        self.resolvers = resolvers
        self.decimals_are_floats = _decimals_resolve_as_floats(resolvers)
        self.at = 0

    def mapping(self, indent: int, depth: int) -> dict:
        """The keys at exactly ``indent`` from here on, with their values."""
        if depth > MAX_PLAIN_DEPTH:
            raise _NotPlain
        lines = self.lines
        result = {}
        while self.at < len(lines):
            line_indent, key, value = lines[self.at]
            if line_indent < indent:
                break
            if line_indent > indent or key is None:
                raise _NotPlain
            key = self.scalar(key)
            if type(key) is not str or key in result:
                raise _NotPlain  # a key read as a number, boolean or null; a duplicate
            self.at += 1
            if value is not None:
                result[key] = self.value(value)
                if self.at < len(lines) and lines[self.at][0] > indent:
                    raise _NotPlain  # a continued scalar or a misplaced line
                continue
            following = lines[self.at] if self.at < len(lines) else None
            if following is not None and following[1] is not None and following[0] > indent:
                result[key] = self.mapping(following[0], depth + 1)
            elif following is not None and following[1] is None and following[0] >= indent:
                result[key] = self.sequence(following[0], depth + 1)
            else:
                result[key] = self.scalar("")
        return result

    def sequence(self, indent: int, depth: int) -> list:
        """The ``- `` items at exactly ``indent`` from here on."""
        lines = self.lines
        result = []
        while self.at < len(lines):
            line_indent, key, value = lines[self.at]
            if line_indent < indent or (line_indent == indent and key is not None):
                break
            if line_indent > indent or key is not None:
                raise _NotPlain
            self.at += 1
            result.append(self.value(value))
        return result

    def value(self, text: str):
        if text[0] == "[":
            if self.decimals_are_floats and _DECIMALS.fullmatch(text):
                return [float(item) for item in text[1:-1].split(",")]
            return [self.scalar(item) for item in _FLOW_ITEM.findall(text)]
        return self.scalar(text)

    def scalar(self, text: str):
        """A plain scalar as PyYAML's resolver and SafeConstructor make it."""
        tag = _STR
        for candidate, regexp in self.resolvers.get(text[:1], ()):
            if regexp.match(text):
                tag = candidate
                break
        if tag == _STR:
            return text
        if tag == _FLOAT and _FLOAT_TEXT.fullmatch(text):
            return float(text)
        if tag == _INT and _INT_TEXT.fullmatch(text):
            return int(text)
        if tag == _NULL:
            return None
        if tag == _BOOL:
            return _BOOL_VALUES[text.lower()]
        raise _NotPlain


def _decimals_resolve_as_floats(resolvers: dict) -> bool:
    """Whether the resolvers read every ``_DECIMAL`` as a float before trying anything else:
    the first one for ``-`` and each digit is PyYAML's float expression, opening with the
    alternative that ``_DECIMAL`` is a narrowing of."""
    for first in "-0123456789":
        candidates = resolvers.get(first) or [(None, None)]
        tag, regexp = candidates[0]
        if tag != _FLOAT or not regexp.pattern.startswith(_FLOAT_FIRST_ALTERNATIVE):
            return False
    return True
