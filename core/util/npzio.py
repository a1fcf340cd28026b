"""Reading ``.npz`` files (models, pose databases) lazily and with their headers checked.

``np.load`` trusts a file: it reads an array's header with ``ast.literal_eval`` and
allocates whatever shape it declares, and a caller that iterates ``npz.files`` reads
every array up front (a 3.2 MB file holding 3.2 GB of zeros took 3.2 GB).
:class:`NpzReader` instead checks, from the zip directory and each array's header and
before reading any data: member count, dtype (never objects), shape, the declared size
against the member's size, a size limit and a compression-ratio limit
(:mod:`core.limits`); then it reads only the arrays asked for. Every problem raises the
caller's error type naming the file and the array.
"""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from tokenize import TokenError

import numpy as np

from core import limits

#: What reading a damaged zip member raises.
_ERRORS = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    OSError,
    EOFError,
    RuntimeError,
    ValueError,
)
#: What numpy's header parser raises on a damaged header (it tokenizes and evaluates it).
_HEADER_ERRORS = (
    SyntaxError,
    TypeError,
    OverflowError,
    MemoryError,
    RecursionError,
    KeyError,
    TokenError,
)

_NPZ_MAGIC = b"PK\x03\x04"
_NPY_MAGIC = b"\x93NUMPY"


@dataclass(frozen=True)
class ArrayHeader:
    shape: tuple[int, ...]
    dtype: np.dtype
    fortran_order: bool
    nbytes: int
    offset: int  # bytes of the member before the data (magic and header)


class NpzReader(Mapping):
    """The arrays of an ``.npz``, read on first access (a Mapping: ``reader["poses"]``).

    ``error`` is the area's error type; ``what`` names the kind of file in messages
    ("a model file", "a pose database").
    """

    def __init__(self, path: str | os.PathLike, error: type[Exception], what: str = "an .npz file"):
        from core.util.fileio import check_regular_file

        self.path = str(path)
        self.error = error
        self.what = what
        check_regular_file(path, error, 2**62)
        try:
            with open(path, "rb") as fh:
                head = fh.read(len(_NPZ_MAGIC))
        except OSError as exc:
            raise error(f"{self.path}: cannot read ({exc.strerror or exc})") from None
        if head.startswith(_NPY_MAGIC[:4]) or head == _NPY_MAGIC[: len(head)] and head:
            raise error(f"{self.path}: a single .npy array, not {what} (.npz)")
        if head != _NPZ_MAGIC:
            if _NPZ_MAGIC.startswith(head):
                raise error(f"{self.path}: truncated ({len(head)} bytes), not {what}")
            raise error(f"{self.path}: not {what} (an .npz archive)")
        try:
            with zipfile.ZipFile(self.path) as z:
                infos = z.infolist()
        except _ERRORS as exc:
            raise error(
                f"{self.path}: not a readable .npz (truncated or corrupt?): {exc}"
            ) from None
        if len(infos) > limits.MAX_NPZ_MEMBERS:
            raise error(
                f"{self.path}: {len(infos):,} members, more than {limits.MAX_NPZ_MEMBERS:,}"
            )
        self._infos = {i.filename[:-4]: i for i in infos if i.filename.endswith(".npy")}
        self._cache: dict[str, np.ndarray] = {}
        self._headers: dict[str, ArrayHeader] = {}

    # Mapping protocol: names without reading anything
    def __iter__(self) -> Iterator[str]:
        return iter(self._infos)

    def __len__(self) -> int:
        return len(self._infos)

    def __contains__(self, name: object) -> bool:
        return name in self._infos

    @property
    def files(self) -> list[str]:
        return list(self._infos)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._infos:
            raise KeyError(name)
        if name not in self._cache:
            self._cache[name] = self._read(name)
        return self._cache[name]

    def fail(self, name: str, problem: str) -> Exception:
        return self.error(f"{self.path}: array '{name}' {problem}")

    def header(self, name: str) -> ArrayHeader:
        """Shape and dtype of ``name`` from its header, checked against the member."""
        if name in self._headers:
            return self._headers[name]
        info = self._infos[name]
        try:
            with zipfile.ZipFile(self.path) as z, z.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    read = np.lib.format.read_array_header_1_0
                elif version == (2, 0):
                    read = np.lib.format.read_array_header_2_0
                else:
                    raise ValueError(f"unsupported .npy format version {version}")
                shape, fortran, dtype = read(fh, max_header_size=10_000)
                offset = fh.tell()
        except _ERRORS + _HEADER_ERRORS as exc:
            raise self.fail(
                name, f"has an unreadable header ({type(exc).__name__}: {exc})"
            ) from None
        if dtype.hasobject:
            raise self.fail(name, "holds Python objects (pickles are never loaded)")
        if not all(isinstance(n, int) and n >= 0 for n in shape):
            raise self.fail(name, f"has a bad shape {shape!r}")
        nbytes = math.prod(shape) * dtype.itemsize  # Python ints: no overflow
        have = info.file_size - offset
        if nbytes != have:
            raise self.fail(
                name,
                f"declares shape {_shape(shape)} ({_bytes(nbytes)}) but holds {_bytes(max(have, 0))}",
            )
        if nbytes > limits.MAX_ARRAY_BYTES:
            raise self.fail(
                name, f"is {_bytes(nbytes)}, more than the {_bytes(limits.MAX_ARRAY_BYTES)} read"
            )
        ratio = info.file_size / max(info.compress_size, 1)
        if info.file_size > limits.RATIO_CHECK_BYTES and ratio > limits.MAX_COMPRESSION_RATIO:
            raise self.fail(
                name,
                f"is {info.file_size:,} bytes compressed {ratio:.0f}:1 into {info.compress_size:,}: "
                "not real data",
            )
        h = ArrayHeader(tuple(shape), dtype, bool(fortran), nbytes, offset)
        self._headers[name] = h
        return h

    def _read(self, name: str) -> np.ndarray:
        h = self.header(name)
        buf = bytearray(h.nbytes)
        try:
            with zipfile.ZipFile(self.path) as z, z.open(self._infos[name]) as fh:
                fh.seek(h.offset)
                view = memoryview(buf)
                got = 0
                while got < h.nbytes:
                    n = fh.readinto(view[got:])
                    if not n:
                        break
                    got += n
                fh.read(1)  # reach the end of the member: zipfile checks the CRC there
        except _ERRORS as exc:
            raise self.fail(name, f"cannot be read (truncated or corrupt?): {exc}") from None
        if got != h.nbytes:
            raise self.fail(name, f"is truncated ({got:,} of {h.nbytes:,} bytes)")
        arr = np.frombuffer(buf, dtype=h.dtype)
        order = "F" if h.fortran_order else "C"
        return arr.reshape(h.shape, order=order)


def _bytes(n: int) -> str:
    return f"{n:,} bytes" if n < 10**15 else f"about 10^{len(str(n)) - 1} bytes"


def _shape(shape) -> str:
    s = repr(tuple(shape))
    return s if len(s) <= 40 else s[:37] + "..."


__all__ = ["ArrayHeader", "NpzReader"]
