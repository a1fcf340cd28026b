"""Read motion-capture files from a file, a folder, or an archive, in place.

CMU distributes its database as zip archives and ``../shared/data/cmu`` ships
``.tar.xz`` archives, so every reader takes any of these without extracting to
disk. Archives are streamed in member order (``.tar.xz`` has no random access);
callers that need pairing (AMC needs its ASF) collect what they read and pair
afterwards.
"""

from __future__ import annotations

import os
import tarfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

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


def _read(p: Path) -> bytes:
    try:
        return p.read_bytes()
    except OSError as exc:
        raise MocapFormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from exc


def _iter_archive(
    p: Path, wanted: tuple[str, ...] | None, progress: ProgressFn | None = None
) -> Iterator[SourceFile]:
    name = str(p).lower()
    total = p.stat().st_size
    if name.endswith(".zip"):
        try:
            zf = zipfile.ZipFile(p)
        except (zipfile.BadZipFile, OSError) as exc:
            raise MocapFormatError(f"not a readable zip archive ({exc})", source=str(p)) from exc
        with zf:
            for info in zf.infolist():
                if info.is_dir() or not _wanted(info.filename, wanted):
                    continue
                try:
                    data = zf.read(info)
                except (zipfile.BadZipFile, OSError, EOFError) as exc:
                    raise MocapFormatError(
                        f"corrupt archive member ({exc})", source=f"{p}:{info.filename}"
                    ) from exc
                if progress is not None:
                    progress(info.header_offset + info.compress_size, total)
                yield SourceFile(f"{p}:{info.filename}", info.filename, data)
        return
    try:
        raw = open(p, "rb")  # noqa: SIM115 - closed below; its position is the progress
    except OSError as exc:
        raise MocapFormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from exc
    try:
        tf = tarfile.open(fileobj=raw, mode="r|*")  # streaming: .tar.xz has no random access
    except (tarfile.TarError, OSError, EOFError) as exc:
        raw.close()
        raise MocapFormatError(f"not a readable tar archive ({exc})", source=str(p)) from exc
    with raw, tf:
        try:
            for info in tf:
                if not info.isfile() or not _wanted(info.name, wanted):
                    continue
                fh = tf.extractfile(info)
                if fh is None:
                    continue
                data = fh.read()
                if progress is not None:
                    progress(raw.tell(), total)
                yield SourceFile(f"{p}:{info.name}", info.name, data)
        except (tarfile.TarError, OSError, EOFError) as exc:
            raise MocapFormatError(f"corrupt or truncated archive ({exc})", source=str(p)) from exc
