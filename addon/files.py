"""Writing files so that nothing is lost: an existing file is only replaced by a complete new one."""

from __future__ import annotations

import os
import tempfile


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path``: a temp file in the same folder, flushed to disk, then renamed
    over ``path``. On any failure the previous file (if any) is untouched and the temp file gone.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    handle, temp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        try:
            mode = os.stat(path).st_mode & 0o7777
        except FileNotFoundError:
            mode = 0o644
        os.chmod(temp, mode)
        os.replace(temp, path)
    except BaseException:
        try:
            os.unlink(temp)
        except FileNotFoundError:
            pass
        raise
