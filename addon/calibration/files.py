"""Writing files so that nothing is lost: an existing file is only replaced by a complete new one.

Every file the project writes goes through ``writing`` (or ``write_bytes_atomic``, which uses it):
a temp file in the output's folder, named for this process (``.NAME.calibration-PID-XXXXXXXX.tmp``),
flushed to disk, given the output's mode (``output_mode``) and renamed over the output. A run
killed before the rename leaves its temp file behind; the next run that writes into that folder
removes it (``remove_stale_temp_files``), never the live temp file of another run.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
import threading
from typing import Iterator, Sequence

from ..errors import CalibrationError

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
            # sized by the file: a buffer of the whole limit cost a small file's read twice over
            data = handle.read(info.st_size + 1)
            if len(data) > info.st_size:  # it grew since: read on to just over the limit
                data += handle.read(limit + 1 - len(data))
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


# --------------------------------------------------------------------------------------------
# the mode of what is written


def output_mode(path) -> int:
    """The permission bits a file written at ``path`` gets: those of the regular file it
    replaces (never setuid, setgid or sticky), else the umask's default (``0o666 & ~umask``).
    A symbolic link, a FIFO or anything else at ``path`` lends nothing: whatever a link points
    to is not the file being replaced (the link is)."""
    try:
        info = os.lstat(path)
    except OSError:
        info = None
    if info is not None and stat.S_ISREG(info.st_mode):
        return stat.S_IMODE(info.st_mode) & 0o777
    return 0o666 & ~current_umask()


_umask_lock = threading.Lock()


def current_umask() -> int:
    """The process's umask, read without changing it where the system says (Linux's
    ``/proc/self/status``); elsewhere set and put back at once, under a lock (meanwhile a file
    made by another thread gets the stricter 0o077, never a looser mode)."""
    try:
        with open("/proc/self/status", "rb") as status:
            for line in status:
                if line.startswith(b"Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _umask_lock:
        mask = os.umask(0o077)
        os.umask(mask)
    return mask


# --------------------------------------------------------------------------------------------
# writing


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` as ``write_bytes_atomic`` does."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through ``writing``: on any failure the previous file (if
    any) is untouched and the temp file gone; the mode follows ``output_mode``."""
    with writing(path) as temp, open(temp, "wb") as stream:
        stream.write(data)


def write_image(path, image, what: str = "image") -> None:
    """Write ``image`` (a numpy array OpenCV can encode; the format from the extension, PNG and
    TIFF keep 16 bits) through ``write_bytes_atomic``."""
    import cv2

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower() or ".png"
    try:
        ok, encoded = cv2.imencode(ext, image)
    except cv2.error:
        ok = False
    if not ok:
        raise cannot_write(path, f"OpenCV cannot encode {what} as {ext!r}")
    write_bytes_atomic(path, encoded.tobytes())


@contextlib.contextmanager
def writing(path, keep_extension: bool = False) -> Iterator[str]:
    """A temp path in ``path``'s folder to write the file to, for a writer that needs a path
    (OpenCV's video writer, Blender's save): when the block ends well the temp file is flushed
    to disk, given ``output_mode(path)`` and renamed over ``path``; when it fails the temp file is
    removed and ``path`` untouched. ``keep_extension``: the temp name ends with ``path``'s
    extension too (a writer that picks the format by it). Failing to write is a
    ``CalibrationError`` naming ``path``."""
    path = os.fspath(path)
    name = os.path.basename(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        remove_stale_temp_files(folder)
        handle, temp = tempfile.mkstemp(prefix=_temp_prefix(name), suffix=_TEMP_END + (
            os.path.splitext(name)[1] if keep_extension else ""), dir=folder)
        os.close(handle)
    except OSError as err:
        raise cannot_write(path, (err.strerror or str(err)).lower()) from None
    try:
        yield temp
        with open(temp, "rb+") as written:
            os.fsync(written.fileno())
        os.chmod(temp, output_mode(path))
        os.replace(temp, path)
    except BaseException as err:
        for leftover in (temp, temp + "@"):  # Blender saves to NAME@ and renames
            with contextlib.suppress(OSError):
                os.unlink(leftover)
        if isinstance(err, OSError):
            raise cannot_write(path, (err.strerror or str(err)).lower()) from None
        raise


#: how a temp file of ``writing`` is named: ``.NAME.calibration-PID-XXXXXXXX.tmp`` (with the
#: output's extension after it for ``keep_extension``, and Blender's ``@`` while it saves)
_TEMP_MARK, _TEMP_END = ".calibration-", ".tmp"
_TEMP_NAME = re.compile(r"\..*\.calibration-(\d+)-[A-Za-z0-9_]+\.tmp(\.[A-Za-z0-9]+)?@?")
_cleaned_folders: set[tuple[int, str]] = set()


def _temp_prefix(name: str) -> str:
    return f".{name[:100]}{_TEMP_MARK}{os.getpid()}-"


def remove_stale_temp_files(folder: str) -> list[str]:
    """Remove the temp files of ``writing`` in ``folder`` that no live process is writing (a
    run killed between its write and its rename); returns their paths. Once per folder and
    process (a recording writes thousands of frames into one folder)."""
    key = (os.getpid(), os.path.abspath(folder))
    if key in _cleaned_folders:
        return []
    _cleaned_folders.add(key)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    for entry in entries:
        found = _TEMP_NAME.fullmatch(entry.name)
        if found is None:
            continue
        try:
            written = entry.stat(follow_symlinks=False).st_mtime
            if _writer_alive(int(found.group(1)), written):
                continue
            os.unlink(entry.path)
            removed.append(entry.path)
        except OSError:  # gone meanwhile, or not ours to remove
            continue
    return removed


def _writer_alive(pid: int, written: float) -> bool:
    """Whether process ``pid`` may still be writing a temp file last written at ``written``:
    it runs (not a zombie) and started before that (else the number was reused since)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        pass
    except OSError:
        return True
    started = _process_start(pid)
    if started is None:
        return True  # no /proc: a live process of that number is taken to be the writer
    if started is False:
        return False
    return started <= written + 2.0  # /proc/stat's boot time has whole seconds


def _process_start(pid: int) -> float | bool | None:
    """When process ``pid`` started (seconds since the epoch), ``False`` for a zombie, ``None``
    where /proc does not say."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as handle:
            fields = handle.read().rsplit(b")", 1)[1].split()
        if fields[0] == b"Z":
            return False
        with open("/proc/stat", "rb") as handle:
            boot = next(float(line.split()[1]) for line in handle if line.startswith(b"btime"))
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


# --------------------------------------------------------------------------------------------
# before the work


def check_output(path, extensions: Sequence[str] = (), what: str = "the output", makes_folder: bool = False) -> None:
    """Refuse, before any work, an output that cannot be written: ``path`` is a folder, its
    extension is not one of ``extensions`` (lower case, with the dot; empty: any), its folder is
    missing (with ``makes_folder``, the writer makes it: the nearest folder that exists is
    checked instead) or cannot be written into. The error names the output and says why."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise cannot_write(path, "it is a folder: give a file name")
    ext = os.path.splitext(path)[1].lower()
    if extensions and ext not in extensions:
        raise cannot_write(path, f"{what}'s name must end in {' or '.join(extensions)}")
    folder = os.path.dirname(os.path.abspath(path))
    if not makes_folder and not os.path.isdir(folder):
        raise cannot_write(path, f"no folder {folder}")
    _check_folder(folder, path)


def check_image_output(path, what: str = "an image") -> None:
    """``check_output`` for what ``write_image`` writes (into a folder it makes): the extension
    must be one OpenCV encodes (PNG, JPEG, TIFF, ...)."""
    import cv2

    check_output(path, makes_folder=True)
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if not ext or not cv2.haveImageWriter("x" + ext):
        raise cannot_write(path, f"{what} is written as .png, .jpg or .tif, not {ext or 'a name without extension'!r}")


def check_output_folder(folder) -> None:
    """Refuse, before any work, an output folder that is a file or cannot be written into
    (made or not yet); the error names the folder."""
    folder = os.fspath(folder)
    _check_folder(os.path.abspath(folder), folder)


def cannot_write(path, why: str) -> CalibrationError:
    """The error for an output that cannot be written: it names the output (as given) and says why."""
    path = os.fspath(path)
    return CalibrationError(f"cannot write {path}: {why}", file=os.path.basename(path.rstrip(os.sep)) or path)


def _check_folder(folder: str, output: str) -> None:
    existing = folder
    while not os.path.lexists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise cannot_write(output, f"{existing} is not a folder")
    if existing == folder:
        remove_stale_temp_files(folder)
        try:  # the honest test: make a file there (permissions, ACLs, read-only mounts, root)
            handle, probe = tempfile.mkstemp(prefix=_temp_prefix("probe"), suffix=_TEMP_END, dir=folder)
            os.close(handle)
            os.unlink(probe)
            return
        except OSError as err:
            reason = (err.strerror or str(err)).lower()
    elif os.access(existing, os.W_OK | os.X_OK):
        return
    else:
        reason = "permission denied"
    raise cannot_write(output, f"the folder {existing} cannot be written into ({reason})")
