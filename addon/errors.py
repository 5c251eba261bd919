"""The one error type of the core: it names the file and the JSON path of what is wrong."""

from __future__ import annotations


class CalibrationError(ValueError):
    """A calibration input is invalid.

    ``str(err)`` reads ``calib.json: cameras[1].imuToCamera: row 4 must be [0, 0, 0, 1]``:
    the file name (when known), the JSON path (when known) and what is wrong.
    """

    def __init__(self, message: str, path: str | None = None, file: str | None = None):
        self.message = message
        self.path = path or None
        self.file = file or None
        super().__init__(self._text())

    def _text(self) -> str:
        parts = [p for p in (self.file, self.path) if p]
        parts.append(self.message)
        return ": ".join(parts)

    def with_file(self, file: str) -> "CalibrationError":
        """The same error, naming ``file`` (keeps a file already named)."""
        return CalibrationError(self.message, self.path, self.file or file)

    def __reduce__(self):
        return (CalibrationError, (self.message, self.path, self.file))


def join_path(base: str, key: str | int) -> str:
    """``join_path('cameras', 1) == 'cameras[1]'``, ``join_path('cameras[1]', 'model')``."""
    if isinstance(key, int):
        return f"{base}[{key}]"
    return f"{base}.{key}" if base else key


def did_you_mean(missing: str, present, where: str | None, known=()) -> str:
    """For a missing field ``missing``: `` (cameras[0] has 'imageWidht': did you mean 'imageWidth'?)``
    when one of the ``present`` keys of its object at ``where`` that is not a ``known`` field is
    one edit from it (a letter added, dropped, changed or two swapped, or only the case differs),
    else ``""``."""
    for key in present:
        if isinstance(key, str) and key != missing and key not in known and _one_edit_apart(key, missing):
            return f" ({where or 'the file'} has {key!r}: did you mean {missing!r}?)"
    return ""


def _one_edit_apart(a: str, b: str) -> bool:
    if a.lower() == b.lower():
        return True
    if abs(len(a) - len(b)) > 1:
        return False
    start = 0
    while start < min(len(a), len(b)) and a[start] == b[start]:
        start += 1
    if len(a) == len(b):
        rest_a, rest_b = a[start + 1:], b[start + 1:]
        swapped = a[start:start + 2] == b[start:start + 2][::-1] and a[start + 2:] == b[start + 2:]
        return rest_a == rest_b or swapped
    longer, shorter = (a, b) if len(a) > len(b) else (b, a)
    return longer[start + 1:] == shorter[start:]
