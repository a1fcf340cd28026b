"""Photos: the declared size checked from the header before decoding, non-files refused.

In the command line (``session new``) and the window alike. Headers are read for the
formats sessions take; their sizes must agree with OpenCV's decoder. Large cases: a
JPEG declaring 32000 x 32000, a real 40000 x 25000 PNG (3 GB of pixels in 3 MB), a
FIFO named ``.jpg``.
"""

from __future__ import annotations

import os
import random
import struct
import time
import zlib

import cv2
import numpy as np
import pytest
from fuzzing import fuzz_settings
from hypothesis import given
from hypothesis import strategies as st

from core import limits
from core.annotate.session import Session, image_size
from core.errors import ImageError, SessionError
from core.photo.images import check_image, read_image

RNG = np.random.default_rng(0)


def _encode(ext: str, w: int = 37, h: int = 23, flags: tuple = ()) -> bytes:
    img = RNG.integers(0, 255, (h, w, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(ext, img, list(flags))
    assert ok
    return buf.tobytes()


FORMATS = {
    "jpg": lambda: _encode(".jpg"),
    "progressive.jpg": lambda: _encode(".jpg", flags=(cv2.IMWRITE_JPEG_PROGRESSIVE, 1)),
    "png": lambda: _encode(".png"),
    "bmp": lambda: _encode(".bmp"),
    "tif": lambda: _encode(".tiff"),
    "lossy.webp": lambda: _encode(".webp", flags=(cv2.IMWRITE_WEBP_QUALITY, 80)),
    "lossless.webp": lambda: _encode(".webp", flags=(cv2.IMWRITE_WEBP_QUALITY, 101)),
    "ppm": lambda: _encode(".ppm"),
}


@pytest.mark.parametrize("name", sorted(FORMATS))
def test_the_header_size_is_the_decoded_size(tmp_path, name):
    p = tmp_path / f"a.{name}"
    p.write_bytes(FORMATS[name]())
    head = check_image(p)
    img = read_image(p)
    assert (head.width, head.height) == (37, 23) == (img.shape[1], img.shape[0])
    assert image_size(p) == (37, 23)


def _jpeg_declaring(w: int, h: int) -> bytes:
    """A small real JPEG whose frame header declares ``w`` x ``h`` (the decoder would
    allocate that much: the bad-inputs case took 2.5 GB)."""
    raw = bytearray(_encode(".jpg", 16, 16))
    i = raw.index(b"\xff\xc0") + 5
    raw[i : i + 4] = struct.pack(">HH", h, w)
    return bytes(raw)


def _png_zeros(w: int, h: int) -> bytes:
    """A real w x h RGB PNG of zeros: each scanline compressed once (full flush) and
    repeated, so gigabytes of pixels take a few MB and milliseconds to make."""
    row = b"\x00" * (1 + 3 * w)
    c = zlib.compressobj(9)
    out = [c.compress(b"") + c.flush(zlib.Z_FULL_FLUSH)]
    block = c.compress(row) + c.flush(zlib.Z_FULL_FLUSH)
    out.extend([block] * h)
    out.append(c.flush(zlib.Z_FINISH))
    adler = 1
    for _ in range(h):
        adler = zlib.adler32(row, adler)
    idat = b"".join(out)
    idat = idat[:-4] + struct.pack(">I", adler)  # the stream's checksum over every row

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_huge_declared_images_are_refused_before_decoding(tmp_path):
    jpg = tmp_path / "big.jpg"
    jpg.write_bytes(_jpeg_declaring(32000, 32000))
    png = tmp_path / "big.png"
    png.write_bytes(_png_zeros(40000, 25000))
    assert png.stat().st_size < 8 * 2**20 and jpg.stat().st_size < 10_000
    small = tmp_path / "small.png"
    small.write_bytes(_png_zeros(300, 200))
    assert read_image(small).shape == (200, 300, 3)  # the generator makes real PNGs
    t0 = time.perf_counter()
    for p, size in [(jpg, r"32000x32000 pixels \(1,024 megapixels\)"), (png, "40000x25000")]:
        with pytest.raises(ImageError, match=rf"{p.name}: .* of {size}.*more than the 100 mega"):
            read_image(p)
        with pytest.raises(SessionError, match=rf"{p.name}: .* of {size}"):
            Session.new().add_images([p])
    assert time.perf_counter() - t0 < 10.0  # refused from the header; a hang guard
    ok = tmp_path / "ok.jpg"
    ok.write_bytes(_jpeg_declaring(10000, 10000))  # 100 megapixels: at the limit
    assert check_image(ok).pixels == limits.MAX_IMAGE_PIXELS


def test_a_fifo_named_jpg_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "photo.jpg"
    os.mkfifo(fifo)
    with pytest.raises(ImageError, match="photo.jpg: not a regular file"):
        read_image(fifo)
    with pytest.raises(SessionError, match="photo.jpg: not a regular file"):
        Session.new().add_images([fifo])
    assert Session.new().add_images([tmp_path]) == []  # a folder of photos skips it


def test_empty_unknown_and_cut_files(tmp_path):
    for name, data, message in [
        ("e.jpg", b"", "empty file"),
        ("t.jpg", b"plain text", "unknown format"),
        ("c.jpg", FORMATS["jpg"]()[:40], "not an image posetrace reads"),
        ("c.png", FORMATS["png"]()[:20], "not an image posetrace reads"),
        (
            "z.png",
            _png_zeros(1, 1).replace(struct.pack(">II", 1, 1), struct.pack(">II", 0, 5)),
            "0x5",
        ),
    ]:
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ImageError, match=rf"{name}: .*{message}"):
            read_image(tmp_path / name)


@st.composite
def mutated_image(draw) -> tuple[str, bytes]:
    name = draw(st.sampled_from(sorted(FORMATS)))
    raw = bytearray(FORMATS[name]())
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    for _ in range(rnd.randint(1, 3)):
        i = rnd.randrange(min(len(raw), rnd.choice([64, 256, len(raw)])))
        op = rnd.choice(["flip", "big", "cut", "insert"])
        if op == "flip":
            raw[i] = rnd.randrange(256)
        elif op == "big":  # a size field pushed up
            raw[i : i + 2] = b"\xff\xff"
        elif op == "cut":
            del raw[max(i, 1) :]
        else:
            raw[i:i] = rnd.randbytes(rnd.randint(1, 8))
    return name, bytes(raw)


@fuzz_settings(80)
@given(case=mutated_image())
def test_fuzz_images(tmp_path_factory, case):
    name, raw = case
    p = tmp_path_factory.mktemp("img") / f"x.{name}"
    p.write_bytes(raw)
    try:
        head = check_image(p)
        img = read_image(p)
    except ImageError as exc:
        assert str(exc).startswith(str(p))
        return
    assert head.pixels <= limits.MAX_IMAGE_PIXELS
    assert img.shape[0] * img.shape[1] <= limits.MAX_IMAGE_PIXELS


def test_the_window_refuses_a_huge_photo_without_decoding_it(tmp_path, qtbot):
    """The window reads photos through the same check: a session photo replaced by a
    JPEG declaring 32000 x 32000 shows a blank canvas and says why, at once."""
    pytest.importorskip("pytestqt")
    from app.window.main_window import MainWindow
    from core.body.skeleton import default_character
    from core.photo.images import MAX_DECODED_MIB
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    ch = default_character()
    photo = tmp_path / "kick.jpg"
    photo.write_bytes(resource_path("photos/mannequin_kick.jpg").read_bytes())
    s = Session.new(ch)
    s.add_images([photo])
    path = s.save(tmp_path / "s.json")
    photo.write_bytes(_jpeg_declaring(32000, 32000))
    t0 = time.perf_counter()
    w = MainWindow(ch, load_prior(resource_path(DEFAULT_PRIOR)), Session.load(path, ch))
    qtbot.addWidget(w)
    msg = w.statusBar().currentMessage()
    assert w.index == 0 and "unreadable (JPEG of 32000x32000 pixels" in msg, msg
    assert time.perf_counter() - t0 < 30.0
    assert MAX_DECODED_MIB * 2**20 >= limits.MAX_IMAGE_PIXELS * 4  # Qt may read what we allow
    w.stop_processes()
