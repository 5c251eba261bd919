"""Writing files so that nothing is lost: an existing file is only replaced by a complete new one."""

from __future__ import annotations

import os
import stat
import tempfile

from .errors import CalibrationError

#: inputs larger than this are refused before they are read (a calibration is a few kB);
#: the command line's ``--max-size`` changes it
MAX_INPUT_BYTES = 16 * 1024 * 1024


def read_input(path, limit: int | None = None) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` (default ``MAX_INPUT_BYTES``).

    A FIFO, a device, a socket or a folder is refused before it is opened (reading one could
    block forever or never end), and so is a file over the limit; errors name the file."""
    path = os.fspath(path)
    name = os.path.basename(path) or path
    limit = MAX_INPUT_BYTES if limit is None else limit
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise CalibrationError(f"not a regular file ({_file_kind(info.st_mode)}): refused unread", file=name)
        if info.st_size > limit:
            raise CalibrationError(f"{info.st_size} bytes, over the input limit of {limit} bytes", file=name)
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except OSError as err:
        raise CalibrationError(f"cannot read: {err.strerror or err}", file=name) from None
    if len(data) > limit:  # it grew while we looked
        raise CalibrationError(f"over the input limit of {limit} bytes", file=name)
    return data


def _file_kind(mode: int) -> str:
    for test, kind in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a plain file"


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` as ``write_bytes_atomic`` does."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path, data: bytes) -> None:
    """Write ``data`` to ``path``: a temp file in the same folder, flushed to disk, then renamed
    over ``path``. On any failure the previous file (if any) is untouched and the temp file gone.
    A replaced file keeps its permissions.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    handle, temp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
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
