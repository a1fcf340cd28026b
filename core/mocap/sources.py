"""Read motion-capture files from a file, a folder, or an archive, in place.

CMU distributes its database as zip archives and ``../shared/data/cmu`` ships
``.tar.xz`` archives, so every reader takes any of these without extracting to
disk. Archives are streamed in member order (``.tar.xz`` has no random access);
callers that need pairing (AMC needs its ASF) collect what they read and pair
afterwards.

Bounded (:mod:`core.limits`): a file or member larger than ``MAX_MOCAP_BYTES``, an
archive with more than ``MAX_ARCHIVE_MEMBERS`` members or more than
``MAX_ARCHIVE_BYTES`` in all is refused from its headers, before anything is
decompressed; every decompression error (corrupt data, an unsupported or encrypted
member) is a :class:`MocapFormatError` naming the archive and the member.
"""

from __future__ import annotations

import io
import lzma
import os
import struct
import tarfile
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import IO

from core import limits
from core.errors import MocapFormatError

MOCAP_SUFFIXES = (".asf", ".amc", ".bvh")
_TAR_SUFFIXES = (".tar", ".tar.gz", ".tgz", ".tar.xz", ".txz", ".tar.bz2", ".tbz2")


@dataclass(frozen=True)
class SourceFile:
    """One file found in a file, folder or archive.

    ``label`` is what error messages show (``archive.tar.xz:member/path`` for a
    member of an archive); ``relpath`` is the POSIX path relative to the root that
    was opened (for a single file: its name), used to pair AMC files with their
    ASF and to derive subject ids.
    """

    label: str
    relpath: str
    data: bytes

    @property
    def suffix(self) -> str:
        return PurePosixPath(self.relpath).suffix.lower()

    @property
    def stem(self) -> str:
        return PurePosixPath(self.relpath).stem

    @property
    def parent(self) -> str:
        return str(PurePosixPath(self.relpath).parent)

    def text(self) -> str:
        """Decode as UTF-8 (latin-1 fallback: some ASF comments are not UTF-8)."""
        try:
            return self.data.decode("utf-8")
        except UnicodeDecodeError:
            return self.data.decode("latin-1")


def is_archive(path: str | os.PathLike) -> bool:
    name = str(path).lower()
    return name.endswith(".zip") or name.endswith(_TAR_SUFFIXES)


ProgressFn = Callable[[int, int], None]


def iter_source_files(
    path: str | os.PathLike,
    suffixes: Iterable[str] | None = MOCAP_SUFFIXES,
    progress: ProgressFn | None = None,
) -> Iterator[SourceFile]:
    """Yield every file under ``path`` whose suffix is in ``suffixes`` (None: all).

    ``path`` may be a single file, a folder (searched recursively, archives inside
    it included) or an archive (.zip, .tar, .tar.gz, .tar.xz, .tar.bz2).
    ``progress(done, total)`` is called with bytes read from disk (compressed bytes
    for archives) so a progress bar can show real progress while streaming.
    Raises :class:`MocapFormatError` for a missing path or a corrupt archive.
    """
    p = Path(path)
    wanted = None if suffixes is None else tuple(s.lower() for s in suffixes)
    if not p.exists():
        raise MocapFormatError("no such file or folder", source=str(p))
    if p.is_dir():
        subs = [s for s in sorted(p.rglob("*")) if s.is_file()]
        subs = [s for s in subs if is_archive(s) or _wanted(s.name, wanted)]
        total = sum(s.stat().st_size for s in subs)
        done = 0
        for sub in subs:
            rel = sub.relative_to(p).as_posix()
            size = sub.stat().st_size
            if is_archive(sub):
                base = done

                def sub_progress(d: int, _t: int, base: int = base) -> None:
                    if progress is not None:
                        progress(base + d, total)

                for member in _iter_archive(sub, wanted, sub_progress):
                    yield SourceFile(member.label, f"{rel}/{member.relpath}", member.data)
            else:
                yield SourceFile(str(sub), rel, _read(sub))
            done += size
            if progress is not None:
                progress(done, total)
        return
    if is_archive(p):
        yield from _iter_archive(p, wanted, progress)
        return
    data = _read(p)
    if progress is not None:
        progress(len(data), len(data))
    yield SourceFile(str(p), p.name, data)


def _wanted(name: str, wanted: tuple[str, ...] | None) -> bool:
    return wanted is None or name.lower().endswith(wanted)


#: What reading a damaged archive raises (zlib, lzma and bz2 errors, an unsupported
#: compression method, an encrypted member, truncated data ...).
_ARCHIVE_ERRORS = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    tarfile.TarError,
    zlib.error,
    lzma.LZMAError,
    EOFError,
    OSError,
    RuntimeError,  # includes NotImplementedError (compression method 9, ...)
    ValueError,
    struct.error,
    OverflowError,
)


_ZIP_METHODS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA)


def _error_name(exc: BaseException) -> str:
    name = type(exc).__name__
    mod = type(exc).__module__
    return f"{mod}.{name}" if name == "error" else name


def _decompressed(raw) -> IO[bytes]:
    """The tar stream inside ``raw`` (gzip, xz, bzip2 or none), as a buffered file:
    tarfile's own stream layer slices its whole buffer on every read, which made a
    20,000-member .tar.gz take 19 s."""
    import bz2
    import gzip
    import io

    magic = raw.read(6)
    raw.seek(0)
    if magic.startswith(b"\x1f\x8b"):
        return gzip.GzipFile(fileobj=raw, mode="rb")
    if magic.startswith(b"\xfd7zXZ\x00"):
        return lzma.LZMAFile(raw, "rb")
    if magic.startswith(b"BZh"):
        return bz2.BZ2File(raw, "rb")
    return io.BufferedReader(_Unclosing(raw))


class _Unclosing(io.RawIOBase):
    """``raw`` seen through a buffer that leaves it open (it is closed by its owner)."""

    def __init__(self, raw):
        self.raw = raw

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        return self.raw.readinto(b)


def _read(p: Path) -> bytes:
    from core.util.fileio import check_regular_file

    try:
        check_regular_file(p, _Refused, limits.MAX_MOCAP_BYTES)
        return p.read_bytes()
    except _Refused as exc:
        raise MocapFormatError(str(exc).split(": ", 1)[1], source=str(p)) from None
    except OSError as exc:
        raise MocapFormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from exc


class _Refused(Exception):
    pass


def _too_large(size: int) -> str | None:
    if size > limits.MAX_MOCAP_BYTES:
        return (
            f"{size:,} bytes uncompressed, more than the {limits.MAX_MOCAP_BYTES:,} "
            "a motion-capture file may have"
        )
    return None


class _Budget:
    """Members and bytes of one archive, checked from each header before reading."""

    def __init__(self, p: Path):
        self.p, self.members, self.bytes = p, 0, 0

    def add(self, size: int) -> None:
        self.members += 1
        self.bytes += max(size, 0)
        if self.members > limits.MAX_ARCHIVE_MEMBERS:
            raise MocapFormatError(
                f"more than {limits.MAX_ARCHIVE_MEMBERS:,} members: not read", source=str(self.p)
            )
        if self.bytes > limits.MAX_ARCHIVE_BYTES:
            raise MocapFormatError(
                f"more than {limits.MAX_ARCHIVE_BYTES:,} bytes uncompressed: not read",
                source=str(self.p),
            )


def _iter_archive(
    p: Path, wanted: tuple[str, ...] | None, progress: ProgressFn | None = None
) -> Iterator[SourceFile]:
    from core.util.fileio import check_regular_file

    name = str(p).lower()
    try:
        total = check_regular_file(p, _Refused, 2**62)
    except _Refused as exc:
        raise MocapFormatError(str(exc).split(": ", 1)[1], source=str(p)) from None
    budget = _Budget(p)
    if name.endswith(".zip"):
        try:
            zf = zipfile.ZipFile(p)
        except _ARCHIVE_ERRORS as exc:
            raise MocapFormatError(f"not a readable zip archive ({exc})", source=str(p)) from None
        with zf:
            infos = zf.infolist()
            for info in infos:
                budget.add(info.file_size)
            for info in infos:
                if info.is_dir() or not _wanted(info.filename, wanted):
                    continue
                where = f"{p}:{info.filename}"
                big = _too_large(info.file_size)
                if big:
                    raise MocapFormatError(big, source=where)
                if info.flag_bits & 0x1:
                    raise MocapFormatError("encrypted (password-protected): not read", where)
                if info.compress_type not in _ZIP_METHODS:
                    raise MocapFormatError(
                        f"compression method {info.compress_type} is not supported (stored, "
                        "deflate, bzip2 and lzma are)",
                        source=where,
                    )
                try:
                    with zf.open(info) as fh:
                        data = fh.read(limits.MAX_MOCAP_BYTES + 1)
                except _ARCHIVE_ERRORS as exc:
                    raise MocapFormatError(
                        f"corrupt or unreadable archive member ({_error_name(exc)}: {exc})",
                        source=where,
                    ) from None
                if len(data) > limits.MAX_MOCAP_BYTES:  # pragma: no cover - zipfile stops
                    raise MocapFormatError(_too_large(len(data)) or "too large", source=where)
                if progress is not None:
                    progress(info.header_offset + info.compress_size, total)
                yield SourceFile(where, info.filename, data)
        return
    try:
        raw = open(p, "rb")  # noqa: SIM115 - closed below; its position is the progress
    except OSError as exc:
        raise MocapFormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from exc
    try:
        stream = _decompressed(raw)
        tf = tarfile.open(fileobj=stream, mode="r|")  # streaming: .tar.xz has no random access
    except _ARCHIVE_ERRORS as exc:
        raw.close()
        raise MocapFormatError(f"not a readable tar archive ({exc})", source=str(p)) from None
    with raw, stream, tf:
        where = str(p)
        try:
            for info in tf:
                tf.members = []  # streaming: keep no list of every member seen
                budget.add(info.size)
                if not info.isfile() or not _wanted(info.name, wanted):
                    continue
                where = f"{p}:{info.name}"
                big = _too_large(info.size)
                if big:
                    raise MocapFormatError(big, source=where)
                fh = tf.extractfile(info)
                if fh is None:
                    continue
                data = fh.read()
                if progress is not None:
                    progress(raw.tell(), total)
                yield SourceFile(where, info.name, data)
                where = str(p)
        except _ARCHIVE_ERRORS as exc:
            raise MocapFormatError(
                f"corrupt or truncated archive ({_error_name(exc)}: {exc})", source=where
            ) from None
