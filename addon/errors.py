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
