"""Reading and writing user-named files safely: regular files only, bounded, atomic.

A path on the command line (or inside a task file) can name anything: a directory, a
named pipe that blocks forever, ``/dev/zero`` that never ends, a symlink to a device, a
folder that does not exist. This module is the one place that turns such paths into
either text or a clear :class:`SafeIOError`, never a hang, a partial file or a traceback.

* :func:`read_text_file` opens without blocking (``O_NONBLOCK``, so a FIFO with no writer
  does not hang the open), checks with ``fstat`` on the opened descriptor (no race with a
  path swapped after a ``stat``) that it is a regular file, and caps the size *while*
  reading (``st_size`` can lie: procfs files report 0, files can grow).
* :func:`write_text_atomic` writes only to an existing regular file or a new name in an
  existing, writable folder, through a temp file in the same folder and ``os.replace``,
  so a reader never sees a partial file and a failed write leaves the old one untouched.

It imports nothing from the rest of the package (only the standard library), so the
compiler and the runtime can both use it.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

#: Exit code of the command line for invalid input (the same as ``errors.EXIT_INVALID_INPUT``).
EXIT_INVALID_INPUT = 2

_READ_CHUNK = 64 * 1024


class SafeIOError(Exception):
    """A path that cannot be read or written as asked. The CLI exits with code 2.

    Attributes:
        path: The path as the user gave it.
        message: What is wrong, without the path.
        line: 1-based line of a decoding problem, if any.
        column: 1-based column of a decoding problem, if any.
        code: A short machine-readable reason (``missing-file``, ``not-regular``, ...).
    """

    exit_code = EXIT_INVALID_INPUT

    def __init__(
        self,
        path: str | os.PathLike[str],
        message: str,
        *,
        code: str = "io",
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.path = _display(path)
        self.message = message
        self.code = code
        self.line = line
        self.column = column
        where = self.path
        if line is not None:
            where += f":{line}" + (f":{column}" if column is not None else "")
        super().__init__(f"{where}: {message}")


#: A path longer than this is shown by its head and tail in messages.
MAX_SHOWN_PATH = 160


def _display(path: str | os.PathLike[str]) -> str:
    """The path as text, with NUL and other control characters made visible, a long one
    shortened to its head and tail (a message is one readable line)."""
    s = os.fspath(path)
    s = s.decode("utf-8", "backslashreplace") if isinstance(s, bytes) else s
    s = s.encode("unicode_escape").decode("ascii") if not s.isprintable() else s
    if len(s) > MAX_SHOWN_PATH:
        s = f"{s[: MAX_SHOWN_PATH - 50]}…({len(s)} characters)…{s[-40:]}"
    return s


def _check_path_text(path: str | os.PathLike[str], what: str) -> str:
    s = os.fspath(path)
    if isinstance(s, bytes):
        s = s.decode("utf-8", "surrogateescape")
    if not s:
        raise SafeIOError(path, f"empty path given for the {what}", code="bad-path")
    if "\x00" in s:
        raise SafeIOError(path, f"the {what} path contains a NUL byte", code="bad-path")
    return s


def file_kind(mode: int) -> str:
    """A human name for a non-regular file type."""
    for test, name in (
        (stat.S_ISREG, "a regular file"),
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a named pipe (FIFO)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _os_reason(e: OSError) -> str:
    return e.strerror or type(e).__name__


def _locate_offset(raw: bytes, offset: int) -> tuple[int, int]:
    """1-based (line, column) of byte ``offset``; the column counts characters."""
    line = raw.count(b"\n", 0, offset) + 1
    start = raw.rfind(b"\n", 0, offset) + 1
    column = len(raw[start:offset].decode("utf-8", "replace")) + 1
    return line, column


def read_bytes_file(path: str | os.PathLike[str], *, what: str, max_bytes: int) -> bytes:
    """Read a regular file of at most ``max_bytes`` without ever blocking on a special file.

    Args:
        path: The file to read.
        what: What the file is, for messages ("run log", ...).
        max_bytes: Refuse files longer than this (counted while reading).

    Returns:
        The file's bytes.

    Raises:
        SafeIOError: The path is missing, not a regular file (directory, FIFO, device,
            socket), unreadable or longer than ``max_bytes``.
    """
    s = _check_path_text(path, what)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(s, flags)
    except FileNotFoundError:
        raise SafeIOError(path, f"{what} not found", code="missing-file") from None
    except NotADirectoryError:
        raise SafeIOError(
            path, f"{what} not found (a part of the path is not a folder)", code="missing-file"
        ) from None
    except OSError as e:
        raise SafeIOError(
            path, f"cannot open the {what}: {_os_reason(e)}", code="unreadable"
        ) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SafeIOError(
                path,
                f"is {file_kind(st.st_mode)}, expected a regular file as the {what}",
                code="not-regular",
            )
        os.set_blocking(fd, True)  # a regular file: ordinary blocking reads from here on
        chunks: list[bytes] = []
        total = 0
        while True:
            try:
                chunk = os.read(fd, min(_READ_CHUNK, max_bytes + 1 - total))
            except OSError as e:
                raise SafeIOError(
                    path, f"cannot read the {what}: {_os_reason(e)}", code="unreadable"
                ) from None
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                head = b"".join(chunks)[:max_bytes]
                line, col = _locate_offset(head, len(head))
                raise SafeIOError(
                    path,
                    f"the {what} is over the {max_bytes}-byte limit (reached here)",
                    code="too-large",
                    line=line,
                    column=col,
                )
    finally:
        os.close(fd)
    return b"".join(chunks)


def read_text_file(path: str | os.PathLike[str], *, what: str, max_bytes: int) -> str:
    """Read a UTF-8 text file that must be a regular file of at most ``max_bytes``.

    Args:
        path: The file to read.
        what: What the file is, for messages ("task file", "scene file", ...).
        max_bytes: Refuse files longer than this (counted while reading).

    Returns:
        The decoded text.

    Raises:
        SafeIOError: As :func:`read_bytes_file`, and for NUL bytes or text that is not
            UTF-8; decoding problems carry their line and column.
    """
    raw = read_bytes_file(path, what=what, max_bytes=max_bytes)
    nul = raw.find(b"\x00")
    if nul >= 0:
        line, col = _locate_offset(raw, nul)
        raise SafeIOError(
            path,
            f"binary file (NUL byte), expected UTF-8 text as the {what}",
            code="binary",
            line=line,
            column=col,
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line, col = _locate_offset(raw, e.start)
        raise SafeIOError(
            path,
            f"not UTF-8 text (byte 0x{raw[e.start]:02x}), expected UTF-8 as the {what}",
            code="binary",
            line=line,
            column=col,
        ) from None


def check_output_path(path: str | os.PathLike[str], *, what: str = "output file") -> Path:
    """Refuse an output path that :func:`write_text_atomic` would refuse, before any work.

    Commands call this first so that a bad ``-o`` fails in milliseconds, not after a
    compile or a run. Returns the path as a :class:`~pathlib.Path`.

    Raises:
        SafeIOError: See :func:`write_text_atomic`.
    """
    s = _check_path_text(path, what)
    p = Path(s)
    try:
        st = os.lstat(s)
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise SafeIOError(
            path, f"cannot use as the {what}: {_os_reason(e)}", code="unwritable"
        ) from None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise SafeIOError(
                path,
                f"is a symbolic link; refusing to replace it with the {what} "
                "(give the link's target or a new name)",
                code="not-regular",
            )
        if not stat.S_ISREG(st.st_mode):
            raise SafeIOError(
                path,
                f"is {file_kind(st.st_mode)}; the {what} must be a regular file or a new name "
                "in an existing folder",
                code="not-regular",
            )
        if not st.st_mode & 0o222:
            raise SafeIOError(
                path, f"is read-only; refusing to replace it with the {what}", code="unwritable"
            )
    parent = p.parent if str(p.parent) else Path(".")
    try:
        pst = os.stat(parent)
    except FileNotFoundError:
        raise SafeIOError(
            path, f"folder '{_display(parent)}' does not exist", code="missing-folder"
        ) from None
    except OSError as e:
        raise SafeIOError(
            path, f"cannot use folder '{_display(parent)}': {_os_reason(e)}", code="unwritable"
        ) from None
    if not stat.S_ISDIR(pst.st_mode):
        raise SafeIOError(path, f"'{_display(parent)}' is not a folder", code="missing-folder")
    # Mode bits, not os.access: as root os.access says yes to a folder marked read-only.
    if not pst.st_mode & 0o222 or not os.access(parent, os.W_OK | os.X_OK):
        raise SafeIOError(path, f"folder '{_display(parent)}' is not writable", code="unwritable")
    return p


def write_text_atomic(
    path: str | os.PathLike[str], text: str, *, what: str = "output file"
) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`write_bytes_atomic`)."""
    write_bytes_atomic(path, text.encode("utf-8"), what=what)


def write_bytes_atomic(
    path: str | os.PathLike[str], data: bytes, *, what: str = "output file", mode: int | None = None
) -> None:
    """Write ``data`` to ``path`` atomically: all of it or nothing.

    Only an existing regular file or a new name in an existing, writable folder is
    written; a directory, a device node, a FIFO, a socket, a symlink, a read-only file or
    folder, or a missing folder is refused. The text goes to a temp file in the same
    folder, is flushed to disk and renamed over ``path``; on any failure the temp file is
    removed and an existing file is left untouched. An existing file keeps its mode; a new
    one gets ``mode`` (default: 0666 less the umask). The rename replaces a name, never
    writes through a link.

    Raises:
        SafeIOError: The path is refused or the write failed (disk full, read-only mount).
    """
    p = check_output_path(path, what=what)
    parent = p.parent if str(p.parent) else Path(".")
    try:
        old_mode = stat.S_IMODE(os.stat(p).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        old_mode = 0o666 & ~umask  # mkstemp makes 0600; give a new file normal permissions
        old_mode = old_mode if mode is None else mode
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
    except OSError as e:
        raise SafeIOError(
            path, f"cannot write the {what}: {_os_reason(e)}", code="unwritable"
        ) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, old_mode)
        os.replace(tmp, p)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise SafeIOError(
            path, f"cannot write the {what}: {_os_reason(e)}", code="unwritable"
        ) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def check_output_folder(
    path: str | os.PathLike[str], *, what: str = "output folder", allow_link: bool = True
) -> Path:
    """Refuse a folder that cannot be created or written, before any work.

    An existing path must be a directory (a symlink to one is followed, unless
    ``allow_link`` is false: then a link is refused) that is writable;
    a missing one must have a writable directory as its nearest existing ancestor (the
    folder is created later, when there is something to write). Nothing is created here.

    Raises:
        SafeIOError: The path is a file, a device, inside a file, or in a read-only place.
    """
    s = _check_path_text(path, what)
    p = Path(s)
    lst = _lstat(p, what)
    if not allow_link and lst is not None and stat.S_ISLNK(lst.st_mode):
        raise SafeIOError(
            path,
            f"is a symbolic link; the {what} must be a real folder (give the link's target)",
            code="not-folder",
        )
    probe = p
    while True:
        try:
            st = os.stat(probe)
            break
        except (FileNotFoundError, NotADirectoryError):
            if probe.parent == probe:
                raise SafeIOError(path, f"no existing folder above the {what}") from None
            probe = probe.parent
        except OSError as e:
            raise SafeIOError(
                path, f"cannot use as the {what}: {_os_reason(e)}", code="unwritable"
            ) from None
    if not stat.S_ISDIR(st.st_mode):
        where = "is" if probe == p else f"is inside '{_display(probe)}', which is"
        raise SafeIOError(
            path, f"{where} {file_kind(st.st_mode)}; the {what} must be a folder", code="not-folder"
        )
    if not st.st_mode & 0o222 or not os.access(probe, os.W_OK | os.X_OK):
        raise SafeIOError(path, f"folder '{_display(probe)}' is not writable", code="unwritable")
    return p


def _lstat(path: str | os.PathLike[str], what: str) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as e:  # a symlink loop, a name too long, no permission
        raise SafeIOError(
            path, f"cannot use as the {what}: {_os_reason(e)}", code="bad-path"
        ) from None


def ensure_output_folder(path: str | os.PathLike[str], *, what: str = "output folder") -> Path:
    """Create (or reuse) an output folder that every writer of a command writes into.

    The folder itself must not be a symbolic link (a link would send the command's files
    elsewhere), must be a writable directory (mode bits, as :func:`check_output_path`), and
    missing folders are created one by one (never through a link). Files go in with
    :func:`write_in_folder`. Call :func:`check_output_folder` first, before the work, so a
    bad path fails at once and nothing is created when the command fails.

    Raises:
        SafeIOError: The path or a part of it is a link, a file or a device, or read-only.
    """
    s = _check_path_text(path, what)
    p = Path(s)
    check_output_folder(p, what=what, allow_link=False)
    missing: list[Path] = []
    probe = p
    while _lstat(probe, what) is None:
        missing.append(probe)
        if probe.parent == probe:
            break
        probe = probe.parent
    for d in reversed(missing):
        try:
            os.mkdir(d)
        except FileExistsError:
            pass
        except OSError as e:
            raise SafeIOError(
                path,
                f"cannot create the {what} '{_display(d)}': {_os_reason(e)}",
                code="unwritable",
            ) from None
    st = _lstat(p, what)
    if st is None or stat.S_ISLNK(st.st_mode):
        raise SafeIOError(
            path,
            f"is a symbolic link; the {what} must be a real folder (give the link's target)",
            code="not-folder",
        )
    if not stat.S_ISDIR(st.st_mode):
        raise SafeIOError(
            path, f"is {file_kind(st.st_mode)}; the {what} must be a folder", code="not-folder"
        )
    if not st.st_mode & 0o222 or not os.access(p, os.W_OK | os.X_OK):
        raise SafeIOError(path, f"folder '{_display(p)}' is not writable", code="unwritable")
    return p


def write_in_folder(
    folder: str | os.PathLike[str], name: str, data: str | bytes, *, what: str = "output file"
) -> Path:
    """Write ``folder/name`` atomically (:func:`write_bytes_atomic`): a plain file name in an
    output folder; an entry there that is a symlink, a folder or a device is refused, never
    written through. Returns the path."""
    if not name or "/" in name or "\\" in name or name in (".", ".."):
        raise SafeIOError(name, f"not a plain file name for the {what}", code="bad-path")
    path = Path(folder) / name
    raw = data.encode("utf-8") if isinstance(data, str) else data
    write_bytes_atomic(path, raw, what=what)
    return path


def open_append(path: str | os.PathLike[str], *, what: str = "output file"):  # type: ignore[no-untyped-def]
    """Open ``path`` for appending text (a log written as it grows: ``trials.jsonl``), never
    through a symlink (``O_NOFOLLOW``) and only as a regular file. The caller closes it."""
    s = _check_path_text(path, what)
    check_output_path(s, what=what)
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
    flags |= getattr(os, "O_CLOEXEC", 0) | os.O_NONBLOCK
    try:
        fd = os.open(s, flags, 0o666)
    except OSError as e:
        raise SafeIOError(
            path, f"cannot write the {what}: {_os_reason(e)}", code="unwritable"
        ) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise SafeIOError(
            path, f"is {file_kind(st.st_mode)}, not a file for the {what}", code="not-regular"
        )
    os.set_blocking(fd, True)
    return os.fdopen(fd, "a", encoding="utf-8")


def check_output_entries(
    folder: str | os.PathLike[str], names: Iterable[str], *, what: str = "output folder"
) -> Path:
    """Before any work: ``folder`` can be an output folder (not a link, a file or a device,
    not read-only: :func:`check_output_folder`) and none of ``names`` inside it is a link,
    a folder or a device (:func:`check_output_path`). Creates nothing."""
    p = check_output_folder(folder, what=what, allow_link=False)
    for name in names:
        entry = p / name
        if _lstat(entry, what) is not None:
            check_output_path(entry, what=f"{what}'s {name}")
    return p


def resolve_path(path: str | os.PathLike[str], *, what: str = "file") -> Path:
    """``Path(path).resolve()``, with a symlink loop or an unusable name as a
    :class:`SafeIOError` (code ``bad-path``) instead of ``RuntimeError`` / ``OSError``."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError) as e:
        reason = _os_reason(e) if isinstance(e, OSError) else "a symbolic link loop"
        raise SafeIOError(path, f"cannot resolve the {what}: {reason}", code="bad-path") from None


def special_file_kind(path: str | os.PathLike[str]) -> str | None:
    """What a path that is not a regular file is (``a named pipe (FIFO)``, ``a directory``),
    or None for a regular file or a path that cannot be looked at (the reader says why)."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return None if stat.S_ISREG(st.st_mode) else file_kind(st.st_mode)
