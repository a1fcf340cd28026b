"""Files the user's work lives in: atomic writes, and reading their JSON.

Atomic writes: a temporary file in the same folder, flushed, fsynced, renamed. A
crash or a full disk mid-write leaves the previous file intact, never half of the
new one. Used for everything that matters: sessions, exports, models. A write that
fails (a full disk) raises an ``OSError`` naming the file the user asked for; the
temporary files a killed save left behind (``.NAME.PID-XXXX.tmp``) are removed by
the next save of the same file.
:func:`read_json` / :func:`loads_json` are the one way JSON is read (constraint sets,
sessions, keypoints, model metadata): bounded size, nesting depth and numbers (see
:mod:`core.limits`), one set of error messages naming the file and the line.
:func:`check_format` is the one check of a file's ``format`` and ``version`` fields.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import stat
import tempfile
import time
from collections.abc import Callable, Collection, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from core import limits
from core.util.checks import short

#: Temporary files of saves running in this process (never cleaned up under them).
_ACTIVE_TMP: set[str] = set()
#: A temporary file without a process id (older posetrace) counts as stale after this.
_LEGACY_TMP_AGE = 60.0
_PID_TMP = re.compile(r"(\d+)-[A-Za-z0-9_]+")
_LEGACY_TMP = re.compile(r"[A-Za-z0-9_]{8}")


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kw) -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; rename onto ``path`` on success.

    Only a regular file (or a new name) is replaced: a symlink is followed and its
    target written (the link stays a link); a character device or FIFO (``/dev/null``,
    a pipe) is written directly, never replaced by a file (as root, ``--json /dev/null``
    used to replace the system's ``/dev/null``; a FIFO nobody reads within
    :data:`FIFO_WAIT_SECONDS` is refused); a read-only file (no write permission
    bit, whoever runs: root too), a name ending in ``/`` and a folder are refused with
    the reason, as an ``OSError`` naming ``path``."""
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open supports modes 'w' and 'wb'")
    raw = os.fspath(path)
    if isinstance(raw, str) and raw.endswith(("/", os.sep)) and raw.strip("/" + os.sep):
        raise IsADirectoryError(
            errno.EISDIR, "ends with '/', a folder's name: give a file name", raw
        )
    target = Path(os.path.realpath(raw)) if os.path.islink(raw) else Path(raw)
    try:
        st = os.stat(target)
    except (OSError, ValueError):
        st = None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise IsADirectoryError(errno.EISDIR, "is a folder: give a file name", raw)
        if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
            with _open_special(target, raw, st, mode, kw) as fh:
                yield fh
            return
        if not stat.S_ISREG(st.st_mode):
            raise OSError(
                errno.EINVAL, "not a regular file (a socket or block device): not written", raw
            )
        if not st.st_mode & 0o222:
            raise PermissionError(
                errno.EACCES,
                f"is read-only (mode {stat.S_IMODE(st.st_mode):04o}): not replaced; make it "
                "writable or write elsewhere",
                raw,
            )
    folder = target.parent if str(target.parent) else Path(".")
    remove_stale_temporaries(target)
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=f"{_tmp_prefix(target)}{os.getpid()}-", suffix=".tmp", dir=folder
        )
    except OSError as exc:  # name the file the user asked for, not our temporary one
        raise type(exc)(exc.errno, f"cannot write here ({exc.strerror})", raw) from None
    _ACTIVE_TMP.add(tmp)
    try:
        if "b" not in mode:
            kw.setdefault("encoding", "utf-8")
            kw.setdefault("newline", "\n")
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _final_mode(target))  # mkstemp makes 0600; keep the usual permissions
        os.replace(tmp, target)
        with contextlib.suppress(OSError):  # make the rename durable where supported
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if exc.filename is None or exc.filename == tmp:  # e.g. ENOSPC from write or fsync
            raise OSError(exc.errno, f"cannot write ({exc.strerror or exc})", raw) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        _ACTIVE_TMP.discard(tmp)


#: How long a write into a FIFO waits for a program to read it (seconds) before it is
#: refused: long enough to start the reader after the writer, never forever.
FIFO_WAIT_SECONDS = 10.0


@contextlib.contextmanager
def _open_special(target: Path, raw: str, st: os.stat_result, mode: str, kw: dict) -> Iterator[IO]:
    """A character device or FIFO, written in place. A FIFO waits for its reader
    :data:`FIFO_WAIT_SECONDS` at most (opened without blocking, tried again), then it is
    refused instead of blocking forever."""
    fifo = stat.S_ISFIFO(st.st_mode)
    flags = os.O_WRONLY | (os.O_NONBLOCK if fifo else 0)
    deadline = time.monotonic() + FIFO_WAIT_SECONDS
    while True:
        try:
            fd = os.open(target, flags)
            break
        except OSError as exc:
            if fifo and exc.errno == errno.ENXIO and time.monotonic() < deadline:
                time.sleep(0.05)  # no reader yet
                continue
            why = (
                f"a pipe no program read within {FIFO_WAIT_SECONDS:g} s: not written"
                if exc.errno == errno.ENXIO
                else f"cannot write ({exc.strerror or exc})"
            )
            raise OSError(exc.errno, why, raw) from None
    if fifo:
        os.set_blocking(fd, True)
    if "b" not in mode:
        kw.setdefault("encoding", "utf-8")
        kw.setdefault("newline", "\n")
    try:
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, f"cannot write ({exc.strerror or exc})", raw) from None
        raise


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two names are one file (symlinks and hard links included); False when
    either does not exist."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def refuse_overwriting_input(
    output: str | os.PathLike | None, inputs, error: type[Exception], what: str = "output"
) -> None:
    """``error`` when ``output`` is one of the files read (``inputs``, names or None): a
    command's result must not replace what it was made from (``solve X.json --json
    X.json`` overwrote its constraint set)."""
    if output is None or os.fspath(output) == "-":
        return
    for inp in inputs:
        if inp is not None and same_file(output, inp):
            raise error(
                f"{output}: is the input {inp}: the {what} would replace it; give another name"
            )


def remove_stale_temporaries(target: str | os.PathLike) -> list[Path]:
    """Remove the temporary siblings of ``target`` that saves killed mid-write left
    (their process is gone; for names without a process id: older than a minute).
    Temporaries of saves still running, here or in another process, are kept."""
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    prefix = _tmp_prefix(target)
    removed = []
    try:
        names = [n for n in os.listdir(folder) if n.startswith(prefix) and n.endswith(".tmp")]
    except OSError:
        return removed
    for name in names:
        middle = name[len(prefix) : -len(".tmp")]
        path = folder / name
        m = _PID_TMP.fullmatch(middle)
        if m:
            if str(path) in _ACTIVE_TMP or _process_alive(int(m.group(1))):
                continue
        elif _LEGACY_TMP.fullmatch(middle):
            try:
                if time.time() - path.stat().st_mtime < _LEGACY_TMP_AGE:
                    continue
            except OSError:
                continue
        else:
            continue
        with contextlib.suppress(OSError):
            path.unlink()
            removed.append(path)
    return removed


def _tmp_prefix(target: Path) -> str:
    """``.NAME.``: the temporary siblings' prefix (a long name cut so that the
    temporary name, 20 characters longer, still fits a file system's 255 bytes)."""
    name = target.name
    raw = name.encode("utf-8", "surrogateescape")
    if len(raw) > 200:
        name = raw[:200].decode("utf-8", "ignore")
    return f".{name}."


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # ours, and not in _ACTIVE_TMP: a save of this process that died
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # someone else's process, or cannot tell: leave the file alone
    return True


def _final_mode(target: Path) -> int:
    try:
        return target.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def check_regular_file(path: str | os.PathLike, error: type[Exception], max_bytes: int) -> int:
    """Size of ``path`` if it is a regular file of at most ``max_bytes``; else ``error``
    naming it. A FIFO, device or socket is refused before it is opened (reading one
    blocks forever or never ends)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:  # an embedded NUL byte
        raise error(f"{path}: not a usable file name ({exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: not a regular file (a pipe, device or socket)")
    if st.st_size > max_bytes:
        raise error(f"{path}: {st.st_size:,} bytes, more than the {max_bytes:,} this reads")
    return st.st_size


def read_json(path: str | os.PathLike, error: type[Exception], kind: str | None = None):
    """Parse a JSON file the user named; ``error`` (the area's error type) names the
    file, and the line for malformed JSON.  ``kind`` ("a session") completes the
    message for non-text files.  A UTF-8 BOM is fine.  Bounded: see :func:`loads_json`
    and :data:`core.limits.MAX_JSON_BYTES`."""
    path = Path(path)
    check_regular_file(path, error, limits.MAX_JSON_BYTES)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limits.MAX_JSON_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > limits.MAX_JSON_BYTES:
        raise error(f"{path}: more than {limits.MAX_JSON_BYTES:,} bytes of JSON")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        tail = f": {kind} is a JSON file" if kind else ""
        raise error(f"{path}: not UTF-8 text (byte {exc.start}){tail}") from None
    return loads_json(text, error, str(path))


class _BadNumber(Exception):
    def __init__(self, token: str, why: str):
        super().__init__(token)
        self.token, self.why = token, why


def _parse_int(s: str) -> int:
    # JSON integers have no leading zeros: more than 16 digits is >= 1e16
    if len(s.lstrip("-")) <= 15:
        return int(s)
    v = int(s) if len(s) <= 40 else None
    if v is None or abs(v) > limits.MAX_JSON_NUMBER:
        raise _BadNumber(s, "out of range")
    return v


def _parse_float(s: str) -> float:
    v = float(s)
    if -limits.MAX_JSON_NUMBER <= v <= limits.MAX_JSON_NUMBER:
        return v
    raise _BadNumber(s, "out of range")


def _parse_constant(s: str) -> float:
    raise _BadNumber(s, "not a number")


_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


def _too_deep(text: str, limit: int) -> int | None:
    """Character offset where nesting first exceeds ``limit``, or None (strings are
    skipped; cheap: the JSON parser itself recurses, so a deep file must not reach it)."""
    import numpy as np

    brackets = _STRING.sub("", text).encode("utf-8", "replace").translate(None, _NOT_BRACKETS)
    if len(brackets) <= 2 * limit:
        depth = np.zeros(1)
    else:
        b = np.frombuffer(brackets, np.uint8)
        depth = np.cumsum(np.where((b == 91) | (b == 123), 1, -1).astype(np.int32))
    if depth.max(initial=0) <= limit:
        return None
    level = 0  # slow scan, only to say where
    for m in re.finditer(r'"[^"\\]*(?:\\.[^"\\]*)*"|[\[\]{}]', text):
        c = m.group()
        if c in "[{":
            level += 1
            if level > limit:
                return m.start()
        elif c in "]}":
            level -= 1
    return len(text)


def _e_notation(v: float) -> str:
    return f"{v:.0e}".replace("e+", "e")


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, max(pos, 0)) + 1


def loads_json(text: str, error: type[Exception], source: str = "JSON") -> Any:
    """Parse JSON text with bounds: nesting depth at most
    :data:`~core.limits.MAX_JSON_DEPTH`, every number finite and within
    +-:data:`~core.limits.MAX_JSON_NUMBER` (``NaN`` / ``Infinity`` refused). Every
    problem raises ``error`` naming ``source`` and the line."""
    import json

    if len(text) > limits.MAX_JSON_BYTES:
        raise error(f"{source}: more than {limits.MAX_JSON_BYTES:,} bytes of JSON")
    pos = _too_deep(text, limits.MAX_JSON_DEPTH)
    if pos is not None:
        raise error(
            f"{source}:{_line_of(text, pos)}: nested more than {limits.MAX_JSON_DEPTH} levels deep"
        )
    try:
        return json.loads(
            text,
            parse_int=_parse_int,
            parse_float=_parse_float,
            parse_constant=_parse_constant,
        )
    except json.JSONDecodeError as exc:
        raise error(f"{source}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    except _BadNumber as exc:
        m = re.search(r"(?<![\w.+-])" + re.escape(exc.token) + r"(?![\w.])", text)
        tok = exc.token if len(exc.token) <= 24 else f"{exc.token[:20]}... ({len(exc.token)} chars)"
        where = f"{source}:{_line_of(text, m.start() if m else 0)}"
        rule = f"JSON numbers must be finite and within +/-{_e_notation(limits.MAX_JSON_NUMBER)}"
        if exc.why == "not a number":
            raise error(f"{where}: {tok} is not a JSON number ({rule})") from None
        raise error(f"{where}: number out of range: {tok} ({rule})") from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise error(f"{source}: nested too deeply") from None


def check_format(
    d: Any,
    error: Callable[[str], Exception],
    source: str | None,
    *,
    format: str | None,
    versions: int | Collection[int],
    kind: str = "a posetrace file",
    format_field: str = "format",
    version_field: str = "version",
    implied: bool = False,
) -> Mapping[str, Any]:
    """``d`` (a parsed JSON file, or an object in one) as a mapping whose ``format``
    field is ``format`` and whose ``version`` field is one of ``versions`` (an integer,
    not ``true``); else ``error`` naming ``source`` (the file; None: the caller adds it)
    and the field, e.g. ``s.json: field 'version': unsupported 3 (this posetrace reads
    1, 2)``. ``format`` None: only the version is checked (a model sidecar has no
    format field); ``implied``: a missing field means the expected value (a camera
    written without ``type`` and ``version``). ``kind`` ("a session") says what the
    file should have been."""
    pre = f"{source}: " if source else ""
    if not isinstance(d, Mapping):
        raise error(f"{pre}{kind} is a JSON object, got {type(d).__name__}")
    if format is not None and (format_field in d or not implied):
        if format_field not in d:
            raise error(
                f"{pre}field {format_field!r} is missing (expected {format!r}: not {kind}?)"
            )
        if d[format_field] != format:
            raise error(
                f"{pre}field {format_field!r}: expected {format!r}, "
                f"got {short(d[format_field])} (not {kind}?)"
            )
    ok = (versions,) if isinstance(versions, int) else tuple(versions)
    reads = f"this posetrace reads {', '.join(map(str, ok))}"
    if version_field in d or not implied:
        if version_field not in d:
            raise error(f"{pre}field {version_field!r} is missing ({reads})")
        v = d[version_field]
        if isinstance(v, bool) or v not in ok:
            raise error(f"{pre}field {version_field!r}: unsupported {short(v)} ({reads})")
    return d
