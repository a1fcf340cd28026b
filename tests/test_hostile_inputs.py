"""The hostile inputs of issue 27, each made here (devices and FIFOs in the test's own
folder, never in /dev) and each a clean error or a right result, within seconds.

Outputs that must not be replaced (a character device, a FIFO, a symlink's target, a
read-only file, a name ending in '/', the command's own input); photos the detector
read without the other readers' checks (a FIFO, a declared 20000x20000, a 30000x10
PNG its passes enlarged); EXIF orientation in PNG and WebP (one decoder for every
path, the window's too); BVH memory by declaration; odd COCO ids; the session size
limit on ``new``/``add``; numba's cache for a user who can write nowhere; and small
ones (a broken pipe, a 1x1 photo, fx=5e-324, loss_scale=1e-300, --photo without --png).
"""

from __future__ import annotations

import json
import os
import stat
import struct
import subprocess
import sys
import threading
import time
import warnings
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.cli.main import main
from core.errors import ConstraintError, MocapFormatError, SessionError

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "resources" / "photos" / "mannequin_kick.jpg"
ROOT = os.geteuid() == 0 if hasattr(os, "geteuid") else False

CONSTRAINTS = {
    "format": "posetrace-constraints",
    "version": 1,
    "prior_weight": 1.0,
    "cameras": {"photo": {"type": "pinhole", "version": 1, "width": 1280, "height": 960,
                          "fx": 1600.0, "R": [[1, 0, 0], [0, -1, 0], [0, 0, -1]],
                          "t": [0, 0.9, 3.75]}},
    "constraints": [
        {"type": "point2d", "point": "head", "camera": "photo", "target": [640, 150]},
        {"type": "point2d", "point": "pelvis", "camera": "photo", "target": [640, 480]},
        {"type": "point2d", "point": "left_ankle", "camera": "photo", "target": [700, 860]},
    ],
}  # fmt: skip


@pytest.fixture
def cset(tmp_path) -> Path:
    p = tmp_path / "c.json"
    p.write_text(json.dumps(CONSTRAINTS))
    return p


def solve(*args) -> int:
    return main(["solve", *map(str, args), "--max-seconds", "2", "--no-flips", "--starts", "1"])


# --------------------------------------------------------------------------- outputs


@pytest.mark.skipif(not ROOT, reason="making a character device needs root")
def test_json_onto_a_character_device_writes_through_it(tmp_path, cset):
    """As root, ``--json /dev/null`` used to replace the system's /dev/null by a file."""
    null = tmp_path / "null"
    os.mknod(null, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # /dev/null's numbers
    assert solve(cset, "--json", null) == 0
    assert stat.S_ISCHR(os.stat(null).st_mode)
    assert not list(tmp_path.glob(".null.*.tmp"))


def test_json_onto_a_fifo_writes_into_it_and_a_fifo_nobody_reads_is_refused(tmp_path, cset):
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    time.sleep(0.2)  # the reader is waiting in open()
    assert solve(cset, "--json", fifo) == 0
    reader.join(10)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert json.loads(got[0])["pose"]
    from core.util import fileio

    fileio.FIFO_WAIT_SECONDS, wait = 0.5, fileio.FIFO_WAIT_SECONDS
    try:
        t0 = time.perf_counter()
        with pytest.raises(OSError, match=r"a pipe no program read within 0.5 s: not written"):
            fileio.atomic_write_text(fifo, "x")
        assert time.perf_counter() - t0 < 3.0 and stat.S_ISFIFO(os.stat(fifo).st_mode)
    finally:
        fileio.FIFO_WAIT_SECONDS = wait


def test_output_onto_a_symlink_writes_its_target_and_keeps_the_link(tmp_path, cset):
    real = tmp_path / "real.bvh"
    real.write_text("old\n")
    link = tmp_path / "link.bvh"
    link.symlink_to(real)
    assert solve(cset, "-o", link) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text().startswith("HIERARCHY")


def test_a_symlinked_session_is_saved_through_the_link(tmp_path):
    from core.annotate.session import Session

    photo = tmp_path / "a.jpg"
    photo.write_bytes(SAMPLE.read_bytes())
    real = tmp_path / "store" / "s.json"
    real.parent.mkdir()
    s = Session.new()
    s.add_images([photo])
    s.save(real)
    link = tmp_path / "s.json"
    link.symlink_to(real)
    s2 = Session.load(link)
    s2.items[0].status = "skipped"
    s2.save()
    assert link.is_symlink() and Session.load(real).items[0].status == "skipped"


def test_read_only_outputs_and_sessions_are_refused_whoever_runs(tmp_path, cset, capsys):
    """0444 files used to be replaced anyway (a rename needs only the folder's write
    permission; as root even that): refused with the reason, left as they were."""
    out = tmp_path / "ro.bvh"
    out.write_text("keep\n")
    out.chmod(0o444)
    assert solve(cset, "-o", out) == 2
    assert "is read-only (mode 0444): not replaced" in capsys.readouterr().err
    assert out.read_text() == "keep\n"
    from core.annotate.session import Session

    photo = tmp_path / "a.jpg"
    photo.write_bytes(SAMPLE.read_bytes())
    s = Session.new()
    s.add_images([photo])
    path = s.save(tmp_path / "s.json")
    before = path.read_bytes()
    path.chmod(0o444)
    with pytest.raises(PermissionError, match="read-only"):
        Session.load(path).save()
    assert path.read_bytes() == before


def test_a_name_ending_in_a_slash_is_refused_and_nothing_written(tmp_path, cset, capsys):
    assert solve(cset, "-o", f"{tmp_path / 'NAME'}/") == 2
    assert "ends with '/', a folder's name" in capsys.readouterr().err
    assert not (tmp_path / "NAME").exists()
    old = tmp_path / "old.bvh"
    old.write_text("old\n")
    assert solve(cset, "-o", f"{old}/") == 2
    assert old.read_text() == "old\n"


def test_a_command_never_writes_onto_its_input(tmp_path, cset, capsys):
    before = cset.read_bytes()
    assert solve(cset, "--json", cset) == 2
    assert "is the input" in capsys.readouterr().err and cset.read_bytes() == before
    alias = tmp_path / "alias.json"
    alias.symlink_to(cset)
    assert solve(cset, "-o", alias) == 2 and cset.read_bytes() == before
    bvh = tmp_path / "a.bvh"
    assert solve(cset, "-o", bvh) == 0
    text = bvh.read_text()
    assert main(["convert", str(bvh), "-o", str(bvh)]) == 2
    assert bvh.read_text() == text


def test_photo_without_png_is_refused_before_anything_is_written(tmp_path, cset, capsys):
    out = tmp_path / "x.bvh"
    assert solve(cset, "-o", out, "--photo", SAMPLE) == 2
    assert "--photo draws under the --png picture" in capsys.readouterr().err
    assert not out.exists()


def test_png_photo_is_checked_from_its_header_before_the_solve(tmp_path, cset, capsys):
    huge = tmp_path / "huge.jpg"
    huge.write_bytes(_jpeg_declaring(20000, 20000))
    t0 = time.perf_counter()
    assert solve(cset, "--png", tmp_path / "p.png", "--photo", huge, "-o", tmp_path / "x.bvh") == 2
    assert "JPEG of 20000x20000 pixels" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 10 and not (tmp_path / "x.bvh").exists()


# --------------------------------------------------------------------------- photos


def _jpeg_declaring(w: int, h: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.zeros((16, 16, 3), np.uint8))
    raw = bytearray(buf.tobytes())
    i = raw.index(b"\xff\xc0") + 5
    raw[i : i + 4] = struct.pack(">HH", h, w)
    return bytes(raw)


def _png(w: int, h: int, extra: bytes = b"") -> bytes:
    raw = b"".join(b"\x00" + b"\xff" * (3 * w) for _ in range(h))

    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ihdr = chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    return (
        b"\x89PNG\r\n\x1a\n"
        + ihdr
        + extra
        + chunk(b"IDAT", zlib.compress(raw, 9))
        + chunk(b"IEND", b"")
    )


def _exif(orientation: int) -> bytes:
    """A little-endian TIFF block with one entry: Orientation."""
    ifd = struct.pack("<H", 1) + struct.pack("<HHIHH", 0x0112, 3, 1, orientation, 0) + b"\0" * 4
    return b"II*\x00" + struct.pack("<I", 8) + ifd


def _png_with_exif(w: int, h: int, orientation: int) -> bytes:
    d = _exif(orientation)
    chunk = struct.pack(">I", len(d)) + b"eXIf" + d + struct.pack(">I", zlib.crc32(b"eXIf" + d))
    return _png(w, h, chunk)


def _webp_with_exif(w: int, h: int, orientation: int) -> bytes:
    img = np.zeros((h, w, 3), np.uint8)
    img[:, : w // 4] = 255
    ok, buf = cv2.imencode(".webp", img, [cv2.IMWRITE_WEBP_QUALITY, 100])
    vp8 = buf.tobytes()[12:]  # the image chunk of a simple WebP
    size = (w - 1).to_bytes(3, "little") + (h - 1).to_bytes(3, "little")
    vp8x = b"VP8X" + struct.pack("<I", 10) + bytes([0x08, 0, 0, 0]) + size  # 0x08: EXIF
    ex = _exif(orientation)
    body = b"WEBP" + vp8x + vp8 + b"EXIF" + struct.pack("<I", len(ex)) + ex
    return b"RIFF" + struct.pack("<I", len(body)) + body


@pytest.mark.parametrize("kind", ["png", "webp"])
def test_exif_orientation_is_one_rule_for_every_reader_the_window_included(tmp_path, kind, qtbot):
    """A PNG with an eXIf chunk or a WebP with EXIF saying 'turned 90 degrees': OpenCV
    rotated it and the window's QImageReader did not, so the window showed a 40x20 photo
    under a 20x40 camera. Every reader now decodes with the same rule (OpenCV's)."""
    pytest.importorskip("pytestqt")
    from app.window.main_window import MainWindow
    from app.window.photo_view import read_photo
    from core.annotate.session import Session, image_size
    from core.body.skeleton import default_character
    from core.photo.detect import read_rgb
    from core.photo.images import read_image
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    photo = tmp_path / f"turned.{kind}"
    photo.write_bytes(_png_with_exif(40, 20, 6) if kind == "png" else _webp_with_exif(40, 20, 6))
    assert read_image(photo).shape[:2] == (40, 20)  # seen turned: 20 wide, 40 tall
    assert image_size(photo) == (20, 40) and read_rgb(photo).shape[:2] == (40, 20)
    img, problem = read_photo(photo)
    assert problem is None and (img.width(), img.height()) == (20, 40)
    ch = default_character()
    s = Session.new(ch)
    s.add_images([photo])
    assert (
        s.constraint_set(0).cameras["photo"].width,
        s.constraint_set(0).cameras["photo"].height,
    ) == (20, 40)
    w = MainWindow(ch, load_prior(resource_path(DEFAULT_PRIOR)), s)
    qtbot.addWidget(w)
    rect = w.photo.scene().sceneRect()
    assert (rect.width(), rect.height()) == (20, 40)
    w.stop_processes()


def test_a_fifo_named_jpg_is_refused_by_the_detector_without_blocking(tmp_path):
    from core.photo.detect import DetectError, read_rgb

    fifo = tmp_path / "photo.jpg"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    with pytest.raises(DetectError, match="not a regular file"):
        read_rgb(fifo)
    assert time.perf_counter() - t0 < 2.0


def test_a_huge_declared_photo_is_refused_by_the_detector_from_its_header(tmp_path):
    from core.photo.detect import DetectError, read_rgb

    huge = tmp_path / "huge.jpg"
    huge.write_bytes(_jpeg_declaring(20000, 20000))  # 629 bytes that decode to 1.2 GB
    with pytest.raises(DetectError, match=r"huge.jpg: JPEG of 20000x20000 pixels"):
        read_rgb(huge)


def test_a_one_pixel_photo_is_named(tmp_path):
    from core.photo.detect import DetectError, read_rgb

    tiny = tmp_path / "tiny.png"
    tiny.write_bytes(_png(1, 1))
    with pytest.raises(DetectError, match=r"tiny.png: a 1x1 photo: detection needs at least 8x8"):
        read_rgb(tiny)


def _run_cli(args: list[str], timeout: float = 120) -> tuple[subprocess.CompletedProcess, int]:
    """The command line in a child process: its result and its peak memory (kB): the
    child's own (:func:`core.util.memory.peak_rss_kb`: ``ru_maxrss`` reported the test
    process's 1.7 GB in the full suite)."""
    code = (
        "import sys; from core.cli.main import main; from core.util.memory import peak_rss_kb; "
        "rc = main(sys.argv[1:]); print('maxrss_kb', peak_rss_kb(), file=sys.stderr); "
        "sys.exit(rc)"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                       env=env, timeout=timeout, cwd=REPO)  # fmt: skip
    rss = int(r.stderr.rsplit("maxrss_kb", 1)[1].split()[0])
    return r, rss


def test_detect_on_hostile_photos_ends_within_seconds_and_memory(tmp_path):
    """``posetrace detect`` on a FIFO named .jpg (blocked forever), a JPEG declaring
    20000x20000 (decoded and searched: 7.8 GB), a legal 30000x10 PNG (enlarged to
    1,200,000x400 by the HOG and face passes: a cv2 traceback after 2.4 GB) and a 1x1
    PNG (no file named): each a clean error or a result, in seconds, under 1.5 GB."""
    from core.photo import detect as D

    if not D.available():
        pytest.skip(D.install_hint())
    os.mkfifo(tmp_path / "fifo.jpg")
    (tmp_path / "huge.jpg").write_bytes(_jpeg_declaring(20000, 20000))
    (tmp_path / "wide.png").write_bytes(_png(30000, 10))
    (tmp_path / "tiny.png").write_bytes(_png(1, 1))
    names = ["fifo.jpg", "huge.jpg", "wide.png", "tiny.png"]
    t0 = time.perf_counter()
    r, rss = _run_cli(["detect", *[str(tmp_path / n) for n in names], "-o", str(tmp_path / "o")])
    assert time.perf_counter() - t0 < 100  # the detector's start is most of it
    assert "Traceback" not in r.stderr and r.returncode == 2, r.stderr
    err = r.stderr
    assert "fifo.jpg: not a regular file" in err and "huge.jpg: JPEG of 20000x20000" in err
    assert "wide.png: nobody detected" in err and "tiny.png: a 1x1 photo" in err
    assert rss < 1_500_000, rss


# --------------------------------------------------------------------------- motion capture


def _zero_channel_bvh(frames: int) -> str:
    body = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 0\n\tJOINT Spine\n\t{\n"
    body += "\t\tOFFSET 0 10 0\n\t\tCHANNELS 0\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 10 0\n\t\t}\n"
    body += "\t}\n}\n"
    return body + f"MOTION\nFrames: {frames}\nFrame Time: 0.0333\n"


def test_frames_that_hold_nothing_are_not_allocated(tmp_path):
    """CHANNELS 0 on every joint and Frames: 10000000: the frames were allocated as
    (frames, joints, 3, 3) (6.9 GiB, a numpy traceback) from a 3.5 KB file."""
    from core.mocap.bvh import parse_bvh

    t0 = time.perf_counter()
    with pytest.raises(
        MocapFormatError, match=r"Frames: 10,000,000 declared but no joint has a channel"
    ) as ei:
        parse_bvh(_zero_channel_bvh(10_000_000), "zero.bvh")
    assert ei.value.line == 17 and time.perf_counter() - t0 < 1.0
    assert parse_bvh(_zero_channel_bvh(1), "one.bvh").num_frames == 1


def test_data_build_goes_on_past_a_zero_channel_file_and_stats_counts_the_frames_there(tmp_path):
    from core.data.dataset import build_database, stats
    from core.retarget.export import write_character_bvh

    folder = tmp_path / "takes"
    folder.mkdir()
    (folder / "zero.bvh").write_text(_zero_channel_bvh(10_000_000))
    from core.body.skeleton import default_character

    ch = default_character()
    write_character_bvh(folder / "good.bvh", ch, np.tile(ch.rest_pose(), (5, 1)))
    text = (folder / "good.bvh").read_text()
    head, motion = text.split("MOTION\n")
    rows = motion.splitlines()
    (folder / "one.bvh").write_text(
        head + "MOTION\nFrames: 10000000\n" + rows[1] + "\n" + rows[2] + "\n"
    )
    db, rep = build_database(folder, ch, fps=None)
    assert rep.clips_read == 1 and len(db) == 5
    failed = dict(rep.clips_failed)
    assert "no joint has a channel" in failed["zero.bvh"] and "truncated" in failed["one.bvh"]
    s = stats(folder)
    assert s["frames"] == 5 + 1 + 1  # good, one.bvh's one frame, zero.bvh's at most one


def test_position_only_channels_are_warned(tmp_path):
    from core.body.skeleton import default_character
    from core.mocap.bvh import parse_bvh
    from core.retarget.figures import FIGURES, figure_bvh
    from core.retarget.retarget import bvh_to_poses

    ch = default_character()
    text = figure_bvh(ch, np.tile(ch.rest_pose(), (4, 1)), FIGURES["mixamo-apose"])
    lines = [
        ln.replace(
            "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Xposition Yposition Zposition"
        )
        for ln in text.split("\n")
    ]
    info: dict = {}
    bvh_to_poses(parse_bvh("\n".join(lines), "pos.bvh"), ch, info=info)
    (w,) = info["warnings"]
    assert "have no rotation channels (mixamorig:Spine" in w and "does not follow them" in w


# --------------------------------------------------------------------------- keypoints, sessions


def _session_with(tmp_path, names: list[str]) -> Path:
    from core.annotate.session import Session

    s = Session.new()
    for n in names:
        (tmp_path / n).write_bytes(_png(96, 128))
    s.add_images([tmp_path / n for n in names])
    return s.save(tmp_path / "s.json")


def test_coco_ids_match_ascii_numbers_only(tmp_path, capsys):
    """'².png' and '①.png' are digits to str.isdigit but not to int(): a traceback in
    session import-keypoints (and 'Internal error' in the window)."""
    s = _session_with(tmp_path, ["².png", "①.png", "7.png"])
    kp = tmp_path / "kp.json"
    kp.write_text(json.dumps([{"image_id": 7, "keypoints": [50, 60, 0.9] * 17, "score": 0.9}]))
    assert main(["session", "import-keypoints", str(s), str(kp)]) == 0
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    from core.annotate.session import Session

    loaded = Session.load(s)
    got = {Path(it.image).name: len(it.constraints.get("constraints", [])) for it in loaded.items}
    assert got["7.png"] > 0 and got["².png"] == 0 and got["①.png"] == 0


def test_two_coco_images_with_one_id_are_refused(tmp_path):
    from core.photo.keypoints import read_keypoints

    d = {
        "images": [{"id": 3, "file_name": "a.jpg"}, {"id": 3, "file_name": "b.jpg"}],
        "annotations": [{"image_id": 3, "keypoints": [1, 2, 2] * 17}],
    }
    p = tmp_path / "coco.json"
    p.write_text(json.dumps(d))
    with pytest.raises(SessionError, match=r"images\[1\].id: 3 is also the id of 'a.jpg'"):
        read_keypoints(p)


def test_session_new_and_add_keep_to_the_photo_limit(tmp_path, monkeypatch, capsys):
    """``session add`` turned a loadable 10,000-photo session into one nothing opens
    (exit 0); now refused before saving (the limit lowered here to keep the test fast:
    the check reads :data:`core.limits.MAX_SESSION_ITEMS`)."""
    from core import limits

    s = _session_with(tmp_path, ["1.png", "2.png"])
    before = s.read_bytes()
    (tmp_path / "3.png").write_bytes(_png(96, 128))
    monkeypatch.setattr(limits, "MAX_SESSION_ITEMS", 2)
    assert main(["session", "add", str(s), str(tmp_path / "3.png")]) == 2
    assert "3 photos, more than the 2 a session holds: nothing written" in capsys.readouterr().err
    assert s.read_bytes() == before
    assert main(["session", "new", str(tmp_path / "1.png"), str(tmp_path / "2.png"),
                 str(tmp_path / "3.png"), "-o", str(tmp_path / "n.json")]) == 2  # fmt: skip
    assert not (tmp_path / "n.json").exists()


def test_session_info_into_a_closed_pipe_ends_quietly(tmp_path):
    """``session info S | head -1`` printed 'posetrace: error: Broken pipe', exit 2."""
    import copy

    s = _session_with(tmp_path, ["1.png"])
    d = json.loads(s.read_text())
    one = d["items"][0]
    d["items"] = []
    for k in range(3000):  # more lines than a pipe holds
        it = copy.deepcopy(one)
        it["image"] = str(tmp_path / f"p{k}.png")
        d["items"].append(it)
    s.write_text(json.dumps(d))
    cmd = f"{sys.executable} -m core.cli.main session info {s} | head -1"
    r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(REPO)}, cwd=REPO)  # fmt: skip
    assert r.stdout.count("\n") == 1 and r.stderr == "", r.stderr


# --------------------------------------------------------------------------- numbers


def test_a_focal_length_of_5e_324_blames_the_focal_length(tmp_path, capsys):
    d = json.loads(json.dumps(CONSTRAINTS))
    d["cameras"]["photo"]["fx"] = 5e-324
    p = tmp_path / "fx.json"
    p.write_text(json.dumps(d))
    assert solve(p) == 2
    err = capsys.readouterr().err
    assert "camera field 'fx': a focal length of 4.94e-324 px is no camera's" in err
    assert "point2d" not in err


def test_a_loss_scale_of_1e_300_is_refused_without_numpys_warnings(tmp_path, capsys):
    d = json.loads(json.dumps(CONSTRAINTS))
    for c in d["constraints"]:
        c["loss"], c["loss_scale"] = "cauchy", 1e-300
    p = tmp_path / "loss.json"
    p.write_text(json.dumps(d))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert solve(p) == 2
    assert "field 'loss_scale': 1e-300 sigmas is outside 0.001 .. 1e+06" in capsys.readouterr().err
    from core.body.skeleton import default_character
    from core.solve.constraints import ConstraintSet

    for c in d["constraints"]:
        c["loss_scale"] = 0.001  # the smallest allowed
    ConstraintSet.from_dict(d, default_character())
    d["constraints"][0]["loss_scale"] = 0.0009
    with pytest.raises(ConstraintError, match="loss_scale"):
        ConstraintSet.from_dict(d, default_character())


def test_numba_caches_in_a_temporary_folder_when_nowhere_else_is_writable(tmp_path, monkeypatch):
    """Run as a user who can write neither the install nor ~/.cache, numba refused the
    kernels ('cannot cache function _rod: no locator available'). The folder is the
    user's own (0700) so the next run loads the kernels instead of compiling them."""
    from numba.core import config

    from core.util import numba_cache

    monkeypatch.setenv("NUMBA_CACHE_DIR", "")  # restored (or removed) after the test
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)
    monkeypatch.setattr(numba_cache, "_CHOSEN", None)
    monkeypatch.setattr(numba_cache.tempfile, "tempdir", str(tmp_path))
    real = numba_cache._writable
    monkeypatch.setattr(numba_cache, "_writable", lambda f: str(tmp_path) in str(f) and real(f))
    got = numba_cache.ensure_numba_cache(REPO / "core" / "body" / "_fk_kernels.py")
    assert got == str(tmp_path / f"posetrace-numba-{os.getuid()}")
    assert os.environ["NUMBA_CACHE_DIR"] == got and stat.S_IMODE(os.stat(got).st_mode) == 0o700
    assert config.CACHE_DIR == got
