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
from collections.abc import Iterable, Iterator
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


def iter_source_files(
    path: str | os.PathLike, suffixes: Iterable[str] | None = MOCAP_SUFFIXES
) -> Iterator[SourceFile]:
    """Yield every file under ``path`` whose suffix is in ``suffixes`` (None: all).

    ``path`` may be a single file, a folder (searched recursively, archives inside
    it included) or an archive (.zip, .tar, .tar.gz, .tar.xz, .tar.bz2).
    Raises :class:`MocapFormatError` for a missing path or a corrupt archive.
    """
    p = Path(path)
    wanted = None if suffixes is None else tuple(s.lower() for s in suffixes)
    if not p.exists():
        raise MocapFormatError("no such file or folder", source=str(p))
    if p.is_dir():
        for sub in sorted(p.rglob("*")):
            if not sub.is_file():
                continue
            rel = sub.relative_to(p).as_posix()
            if is_archive(sub):
                for member in _iter_archive(sub, wanted):
                    yield SourceFile(member.label, f"{rel}/{member.relpath}", member.data)
            elif _wanted(rel, wanted):
                yield SourceFile(str(sub), rel, _read(sub))
        return
    if is_archive(p):
        yield from _iter_archive(p, wanted)
        return
    yield SourceFile(str(p), p.name, _read(p))


def _wanted(name: str, wanted: tuple[str, ...] | None) -> bool:
    return wanted is None or name.lower().endswith(wanted)


def _read(p: Path) -> bytes:
    try:
        return p.read_bytes()
    except OSError as exc:
        raise MocapFormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from exc


def _iter_archive(p: Path, wanted: tuple[str, ...] | None) -> Iterator[SourceFile]:
    name = str(p).lower()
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
                yield SourceFile(f"{p}:{info.filename}", info.filename, data)
        return
    try:
        tf = tarfile.open(p, mode="r|*")  # streaming: .tar.xz has no random access
    except (tarfile.TarError, OSError, EOFError) as exc:
        raise MocapFormatError(f"not a readable tar archive ({exc})", source=str(p)) from exc
    with tf:
        try:
            for info in tf:
                if not info.isfile() or not _wanted(info.name, wanted):
                    continue
                fh = tf.extractfile(info)
                if fh is None:
                    continue
                data = fh.read()
                yield SourceFile(f"{p}:{info.name}", info.name, data)
        except (tarfile.TarError, OSError, EOFError) as exc:
            raise MocapFormatError(f"corrupt or truncated archive ({exc})", source=str(p)) from exc
