"""Files the user's work lives in: atomic writes, and reading their JSON.

Atomic writes: a temporary file in the same folder, flushed, fsynced, renamed. A
crash or a full disk mid-write leaves the previous file intact, never half of the
new one. Used for everything that matters: sessions, exports, models.
:func:`read_json` reads the JSON files (constraint sets, sessions, keypoints) with one
set of error messages naming the file and the line.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kw) -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; rename onto ``path`` on success."""
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open supports modes 'w' and 'wb'")
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder: give a file name", str(target))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:  # name the file the user asked for, not our temporary one
        raise type(exc)(exc.errno, f"cannot write here ({exc.strerror})", str(target)) from None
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
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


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


def read_json(path: str | os.PathLike, error: type[Exception], kind: str | None = None):
    """Parse a JSON file the user named; ``error`` (the area's error type) names the
    file, and the line for malformed JSON.  ``kind`` ("a session") completes the
    message for non-text files.  A UTF-8 BOM is fine."""
    import json

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        tail = f": {kind} is a JSON file" if kind else ""
        raise error(f"{path}: not UTF-8 text (byte {exc.start}){tail}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
