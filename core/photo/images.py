"""Photos: a file's declared size read from its header and checked before any decoding.

A decoder allocates what the header declares: a 1,750-byte JPEG declaring 20000 x 20000
took 2.5 GB in ``posetrace session new``, and a FIFO named ``.jpg`` blocked forever
(here and in the window's reader). :func:`check_image` refuses, without decoding:
anything but a regular file, a file over :data:`~core.limits.MAX_IMAGE_BYTES`, a format
whose header it cannot read, and a declared size over
:data:`~core.limits.MAX_IMAGE_PIXELS` (100 megapixels, a 12,000 x 8,000 photo). The
header readers are small and cover the formats sessions take (JPEG, PNG, BMP, TIFF,
WebP, and PNM). :func:`read_image` then decodes with OpenCV; the window calls
:func:`check_image` before Qt reads a photo.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from core import limits
from core.errors import ImageError


@dataclass(frozen=True)
class ImageHeader:
    """What a file declares: pixel size as stored (before any EXIF rotation) and format."""

    width: int
    height: int
    format: str

    @property
    def pixels(self) -> int:
        return self.width * self.height


class _Bad(Exception):
    pass


#: Memory (MiB) a decoder takes for the largest image allowed, at 4 bytes per pixel (what
#: Qt's reader allocates): the window's reader limit, so it reads what sessions accept.
MAX_DECODED_MIB = -(-limits.MAX_IMAGE_PIXELS * 4 // 2**20)


def image_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` must not be given to a decoder (the reason of :func:`check_image`'s
    error, without the file name), or ``None`` when its header is fine."""
    try:
        check_image(path)
    except ImageError as exc:
        msg = str(exc)
        prefix = f"{Path(path)}: "
        return msg[len(prefix) :] if msg.startswith(prefix) else msg
    return None


def check_image(path: str | os.PathLike) -> ImageHeader:
    """The header of the image file ``path``, checked: :class:`ImageError` naming the
    file when it is not a regular file, too large, not a format read here, or declares
    more than :data:`~core.limits.MAX_IMAGE_PIXELS` pixels. Nothing is decoded."""
    from core.util.fileio import check_regular_file

    p = Path(path)
    size = check_regular_file(p, ImageError, limits.MAX_IMAGE_BYTES)
    if size == 0:
        raise ImageError(f"{p}: empty file, not an image")
    try:
        with open(p, "rb") as fh:
            head = _read_header(fh, size)
    except OSError as exc:
        raise ImageError(f"{p}: cannot read the image ({exc.strerror or exc})") from None
    except (_Bad, struct.error, ValueError, IndexError) as exc:
        why = str(exc) or "damaged header"
        raise ImageError(f"{p}: not an image posetrace reads ({why})") from None
    if head.width < 1 or head.height < 1:
        raise ImageError(f"{p}: {head.format} declares a {head.width}x{head.height} image")
    if head.pixels > limits.MAX_IMAGE_PIXELS:
        raise ImageError(
            f"{p}: {head.format} of {head.width}x{head.height} pixels "
            f"({head.pixels / 1e6:,.0f} megapixels), more than the "
            f"{limits.MAX_IMAGE_PIXELS / 1e6:.0f} megapixels posetrace reads"
        )
    return head


def read_image(path: str | os.PathLike):
    """The photo decoded by OpenCV (BGR, EXIF orientation applied, as viewers and
    detectors see it), after :func:`check_image`."""
    import cv2
    import numpy as np

    p = Path(path)
    check_image(p)
    try:
        data = np.fromfile(p, dtype=np.uint8)  # not cv2.imread: it fails on non-ASCII paths
    except OSError as exc:
        raise ImageError(f"{p}: cannot read the image ({exc.strerror or exc})") from None
    try:
        img = cv2.imdecode(data, cv2.IMREAD_COLOR)
    except cv2.error as exc:
        raise ImageError(f"{p}: OpenCV cannot decode the image ({exc.err})") from None
    if img is None:
        raise ImageError(f"{p}: not an image OpenCV can read")
    return img


# --- headers ---------------------------------------------------------------------------


def _read_header(fh: BinaryIO, size: int) -> ImageHeader:
    start = fh.read(32)
    if start.startswith(b"\xff\xd8"):
        return _jpeg(fh, size)
    if start.startswith(b"\x89PNG\r\n\x1a\n"):
        if start[12:16] != b"IHDR":
            raise _Bad("PNG without IHDR")
        w, h = struct.unpack(">II", start[16:24])
        return ImageHeader(w, h, "PNG")
    if start.startswith(b"BM"):
        dib = struct.unpack("<I", start[14:18])[0]
        if dib == 12:
            w, h = struct.unpack("<HH", start[18:22])
        else:
            w, h = struct.unpack("<ii", start[18:26])
        return ImageHeader(abs(w), abs(h), "BMP")
    if start[:4] in (b"II*\x00", b"MM\x00*"):
        return _tiff(fh, start[:2] == b"II")
    if start[:4] == b"RIFF" and start[8:12] == b"WEBP":
        return _webp(start + fh.read(32))
    if start[:1] == b"P" and start[1:2] in b"123456" and len(start) > 2:
        return _pnm(start + fh.read(1024))
    raise _Bad("unknown format: JPEG, PNG, BMP, TIFF, WebP and PNM are read")


#: JPEG start-of-frame markers (C4 DHT, C8 JPG and CC DAC are not frames).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg(fh: BinaryIO, size: int) -> ImageHeader:
    pos = 2
    while pos < size:
        fh.seek(pos)
        b = fh.read(1)
        if b != b"\xff":
            raise _Bad("JPEG marker expected")
        while b == b"\xff":  # fill bytes
            b = fh.read(1)
        if not b:
            break
        m = b[0]
        if m == 0x01 or 0xD0 <= m <= 0xD8:  # markers without a length
            pos = fh.tell()
            continue
        if m in (0xD9, 0xDA):
            raise _Bad("JPEG without a frame header before its data")
        (length,) = struct.unpack(">H", fh.read(2))
        if length < 2:
            raise _Bad("JPEG segment length")
        if m in _SOF:
            seg = fh.read(5)
            h, w = struct.unpack(">HH", seg[1:5])
            return ImageHeader(w, h, "JPEG")
        pos = fh.tell() + length - 2
    raise _Bad("JPEG without a frame header")


def _tiff(fh: BinaryIO, little: bool) -> ImageHeader:
    e = "<" if little else ">"
    fh.seek(4)
    (ifd,) = struct.unpack(e + "I", fh.read(4))
    fh.seek(ifd)
    (n,) = struct.unpack(e + "H", fh.read(2))
    if n > 4096:
        raise _Bad("TIFF directory too long")
    w = h = None
    for _ in range(n):
        tag, typ, count, value = struct.unpack(e + "HHI4s", fh.read(12))
        if tag in (256, 257):
            v = struct.unpack(e + ("H" if typ == 3 else "I"), value[: 2 if typ == 3 else 4])[0]
            if tag == 256:
                w = v
            else:
                h = v
    if w is None or h is None:
        raise _Bad("TIFF without ImageWidth and ImageLength")
    return ImageHeader(w, h, "TIFF")


def _webp(head: bytes) -> ImageHeader:
    kind = head[12:16]
    if kind == b"VP8 ":
        if head[23:26] != b"\x9d\x01\x2a":
            raise _Bad("WebP VP8 start code")
        w, h = struct.unpack("<HH", head[26:30])
        return ImageHeader(w & 0x3FFF, h & 0x3FFF, "WebP")
    if kind == b"VP8L":
        if head[20] != 0x2F:
            raise _Bad("WebP VP8L signature")
        bits = int.from_bytes(head[21:25], "little")
        return ImageHeader((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1, "WebP")
    if kind == b"VP8X":
        w = int.from_bytes(head[24:27], "little") + 1
        h = int.from_bytes(head[27:30], "little") + 1
        return ImageHeader(w, h, "WebP")
    raise _Bad("WebP chunk")


def _pnm(head: bytes) -> ImageHeader:
    fields: list[bytes] = []
    for line in head[2:].split(b"\n"):
        fields += line.split(b"#", 1)[0].split()
        if len(fields) >= 2:
            break
    if len(fields) < 2 or not all(f.isdigit() and len(f) < 10 for f in fields[:2]):
        raise _Bad("PNM size")
    return ImageHeader(int(fields[0]), int(fields[1]), "PNM")
