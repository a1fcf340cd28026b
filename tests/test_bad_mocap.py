"""Motion-capture readers refuse bad input cleanly: BVH, ASF/AMC, zip and tar archives.

Fuzzed through what ``posetrace data build`` / ``convert`` do (read, pair, convert to
the character): only :class:`MocapFormatError` or finite poses come out. The large
cases (archive bombs, many members, many joints) are made here, small and fast.
"""

from __future__ import annotations

import io
import os
import random
import re
import tarfile
import time
import zipfile

import bombs
import numpy as np
import pytest
import synth
from fuzzing import fuzz_settings
from hypothesis import given
from hypothesis import strategies as st

from core import limits
from core.body.skeleton import default_character
from core.data.dataset import iter_converted, stats
from core.errors import DatasetError, MocapFormatError
from core.mocap.asf import parse_asf
from core.mocap.bvh import parse_bvh, read_bvh_any
from core.mocap.sources import iter_source_files
from core.retarget.export import write_character_bvh
from core.retarget.retarget import bvh_to_poses

CH = default_character()
X3 = synth.random_poses(CH, np.random.default_rng(3), 3)


def _bvh_text(tmp_path_factory) -> str:
    p = tmp_path_factory.mktemp("seed") / "seed.bvh"
    write_character_bvh(p, CH, X3)
    return p.read_text()


@pytest.fixture(scope="module")
def bvh_text(tmp_path_factory):
    return _bvh_text(tmp_path_factory)


ASF = synth.character_asf(CH)
AMC = synth.character_amc(CH, X3, digits=6)

#: Number spellings that broke readers: denormals, overflow, thousands of digits.
_EXTREME = ["1e-320", "5e-324", "1e300", "-1e308", "1e999", "9" * 400, "9" * 5000, "0", "-0",
            "1e20", "100000000000000000000", "nan", "inf", "0.0000001"]  # fmt: skip
_NUM = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


@st.composite
def numbers_pushed(draw, text: str) -> str:
    """``text`` with 1-3 of its numbers replaced by extreme spellings, and maybe a few
    characters edited."""
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    spans = [m.span() for m in _NUM.finditer(text)]
    for _ in range(rnd.randint(1, 3)):
        a, b = rnd.choice(spans[: rnd.choice([40, len(spans)])])  # the header more often
        new = rnd.choice(_EXTREME)
        text = text[:a] + new + text[b:]
        spans = [m.span() for m in _NUM.finditer(text)]
    if rnd.random() < 0.3:
        i = rnd.randrange(len(text))
        text = text[:i] + rnd.choice(["\n", "}", "{", " ", "JOINT x\n{", "-", "."]) + text[i + 1 :]
    return text


def _convert_folder(folder) -> tuple[list, list]:
    errors: list[tuple[str, str]] = []
    clips = list(iter_converted(folder, CH, on_error=lambda n, r: errors.append((n, r))))
    return clips, errors


# --- the bad-inputs cases, made here ---------------------------------------------------


def _one_joint(frames: str, time_: str = "0.01") -> str:
    return (
        f"HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\n}}\nMOTION\nFrames: {frames}\nFrame Time: {time_}\n"
    )


@pytest.mark.parametrize(
    "text, message",
    [
        (
            _one_joint("100000000000000000000"),
            r":7: frame count 100000000000000000000 is more than the 10,000,000",
        ),
        (_one_joint("9" * 5000), r":7: frame count 9{20}\.\.\. \(5000 characters\)"),
        (_one_joint("3", "1e-300"), r":8: Frame Time must be positive, between 0.0001 and 10 s"),
        (_one_joint("3", "1e9"), r":8: Frame Time out of range"),
        (_one_joint("0").replace("OFFSET 0 0 0", "OFFSET 0 1e300 0"), r":4: OFFSET of 'a' out of"),
    ],
    ids=["frames 1e20", "frames 5000 digits", "tiny frame time", "huge frame time", "offset"],
)
def test_bvh_numbers_out_of_range(text, message):
    with pytest.raises(MocapFormatError, match=message):
        parse_bvh(text, "x.bvh")


def test_frame_values_out_of_range_name_the_line(bvh_text):
    lines = bvh_text.split("\n")
    k = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 2
    lines[k] = "1e300 " + lines[k].split(" ", 1)[1]
    with pytest.raises(MocapFormatError, match="out of range") as e:
        parse_bvh("\n".join(lines), "x.bvh")
    assert e.value.line == k + 1


def test_data_stats_of_an_unusable_header(tmp_path):
    p = tmp_path / "s.bvh"
    p.write_text(_one_joint("9" * 400))
    with pytest.raises(DatasetError, match=r"s.bvh: frame count 9{20}\.\.\. out of range"):
        stats(p)


def test_asf_units_and_lengths_out_of_range(tmp_path):
    for old, new, message in [
        (r"length 0\.45", "length 1e-320", r"units length must be positive, between 0.0001"),
        (r"length 0\.45", "length 1e5", r"units length must be positive"),
    ]:
        with pytest.raises(MocapFormatError, match=message):
            parse_asf(re.sub(old + r"\d*", new, ASF, count=1), "u.asf")
    bone = re.search(r"\n(\s+length )([0-9.]+)", ASF.split(":bonedata", 1)[1]).group(0)
    text = ASF.replace(bone, bone.split("length")[0] + "length 1e300", 1)
    with pytest.raises(MocapFormatError, match=r"length: value out of range"):
        parse_asf(text, "u.asf")
    (tmp_path / "07.asf").write_text(re.sub(r"length 0\.45\d*", "length 1e-320", ASF, count=1))
    (tmp_path / "07_01.amc").write_text(AMC)
    clips, errors = _convert_folder(tmp_path)
    assert not clips and "units length" in errors[0][1]  # was: poses contain NaN


def test_a_hierarchy_of_100000_joints_is_refused_quickly(tmp_path):
    lines = [
        "HIERARCHY",
        "ROOT j0",
        "{",
        " OFFSET 0 0 0",
        " CHANNELS 3 Zrotation Yrotation Xrotation",
    ]
    for i in range(1, 100_000):
        lines += [f"JOINT j{i}", "{", " OFFSET 0 1 0"]
    lines += ["}"] * 100_000 + ["MOTION", "Frames: 1", "Frame Time: 0.01", "0 0 0"]
    p = tmp_path / "many.bvh"
    p.write_text("\n".join(lines) + "\n")
    t0 = time.perf_counter()
    with pytest.raises(MocapFormatError, match=r"many.bvh:3003: more than 1,000 joints"):
        list(read_bvh_any(p))
    assert time.perf_counter() - t0 < 10.0  # was 12.8 s; a hang guard, not a benchmark
    lines = [ln for ln in lines if ln]
    ok = "\n".join(
        lines[: 5 + 3 * 999] + ["}"] * 1000 + ["MOTION", "Frames: 0", "Frame Time: 0.01"]
    )
    assert parse_bvh(ok, "ok.bvh").skeleton.num_joints == 1000


# --- archives --------------------------------------------------------------------------


def _zip(path, members: dict[str, bytes], method=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


def test_zip_errors_name_the_archive_and_member(tmp_path, bvh_text):
    data = bvh_text.encode()
    good = _zip(tmp_path / "g.zip", {"d/a.bvh": data})
    raw = bytearray(good.read_bytes())
    i = raw.index(b"d/a.bvh") + len("d/a.bvh") + 40  # inside the deflated data
    raw[i : i + 8] = b"\x00\xff\x13\x37\x00\xff\x13\x37"
    (tmp_path / "corrupt.zip").write_bytes(bytes(raw))
    method = bytearray(good.read_bytes())
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):  # compression method 9 (deflate64)
        k = method.index(sig) + (8 if sig == b"PK\x03\x04" else 10)
        method[k : k + 2] = b"\x09\x00"
    (tmp_path / "method9.zip").write_bytes(bytes(method))
    enc = bytearray(good.read_bytes())
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):  # the encrypted flag
        k = enc.index(sig) + (6 if sig == b"PK\x03\x04" else 8)
        enc[k] |= 1
    (tmp_path / "encrypted.zip").write_bytes(bytes(enc))
    for name, message in [
        ("corrupt.zip", r"corrupt.zip:d/a.bvh: corrupt or unreadable archive member \("),
        ("method9.zip", r"method9.zip:d/a.bvh: compression method 9 is not supported"),
        ("encrypted.zip", r"encrypted.zip:d/a.bvh: encrypted \(password-protected\)"),
    ]:
        with pytest.raises(MocapFormatError, match=message):
            list(read_bvh_any(tmp_path / name))


@pytest.mark.parametrize("kind", ["zip", "tar.gz"])
def test_an_archive_bomb_is_refused_from_its_header(tmp_path, kind):
    if kind == "zip":
        p = bombs.zip_with_big_bvh(tmp_path / "bomb.zip", 600)  # 0.6 GB in 1.9 MB
    else:
        p = bombs.targz_with_big_bvh(tmp_path / "bomb.tar.gz", 720)  # 720 MB in 2.2 MB
    assert p.stat().st_size < 3 * 2**20
    t0 = time.perf_counter()
    with pytest.raises(
        MocapFormatError, match=rf"bomb.{kind}:take.bvh: .* bytes uncompressed, more"
    ):
        list(iter_source_files(p))
    with pytest.raises(MocapFormatError, match="take.bvh: .* bytes uncompressed"):
        stats(p)
    assert time.perf_counter() - t0 < 10.0  # refused before decompressing; a hang guard


def test_a_tar_of_20000_members_is_refused_and_a_big_plain_file_too(tmp_path):
    bvh = bombs.bvh_header(2) + bombs.FRAME * 2
    p = tmp_path / "many.tar.gz"
    with tarfile.open(p, "w:gz", compresslevel=1) as tf:
        for i in range(20_000):
            info = tarfile.TarInfo(f"d/{i:05d}.bvh")
            info.size = len(bvh)
            tf.addfile(info, io.BytesIO(bvh))
    t0 = time.perf_counter()
    with pytest.raises(MocapFormatError, match=r"many.tar.gz: more than 10,000 members"):
        stats(p)
    assert time.perf_counter() - t0 < 60.0  # was 19 s; refused after 10,000 headers
    with tarfile.open(tmp_path / "ok.tar.xz", "w:xz") as tf:  # every compression, streamed
        for i in range(3):
            info = tarfile.TarInfo(f"d/{i}.bvh")
            info.size = len(bvh)
            tf.addfile(info, io.BytesIO(bvh))
    assert [f.relpath for f in iter_source_files(tmp_path / "ok.tar.xz")] == [
        "d/0.bvh",
        "d/1.bvh",
        "d/2.bvh",
    ]
    big = tmp_path / "big.bvh"
    with open(big, "wb") as fh:
        fh.truncate(limits.MAX_MOCAP_BYTES + 1)  # sparse: no disk used
    with pytest.raises(MocapFormatError, match=r"big.bvh: .* bytes, more than the 134,217,728"):
        list(read_bvh_any(big))


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "take.bvh"
    os.mkfifo(fifo)
    with pytest.raises(MocapFormatError, match="take.bvh: not a regular file"):
        list(read_bvh_any(fifo))
    assert [f.label for f in iter_source_files(tmp_path)] == []  # a folder walk skips it


# --- fuzz ------------------------------------------------------------------------------


def _check_poses(motion):
    X, _ = bvh_to_poses(motion, CH)
    assert np.all(np.isfinite(X))


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_bvh_file_to_poses(tmp_path_factory, bvh_text, data):
    text = data.draw(numbers_pushed(bvh_text))
    p = tmp_path_factory.mktemp("bvh") / "f.bvh"
    p.write_text(text)
    try:
        for m in read_bvh_any(p):
            _check_poses(m)
    except MocapFormatError as exc:
        assert str(exc).startswith(str(p))


@fuzz_settings(40)
@given(data=st.data())
def test_fuzz_asf_amc_folder_to_poses(tmp_path_factory, data):
    which = data.draw(st.sampled_from(["asf", "amc", "both"]))
    asf = data.draw(numbers_pushed(ASF)) if which != "amc" else ASF
    amc = data.draw(numbers_pushed(AMC)) if which != "asf" else AMC
    d = tmp_path_factory.mktemp("asfamc")
    (d / "07.asf").write_text(asf)
    (d / "07_01.amc").write_text(amc)
    clips, errors = _convert_folder(d)
    for c in clips:
        assert np.all(np.isfinite(c.poses)) and c.poses.shape[1] == CH.n_pose
    for name, reason in errors:
        assert name in ("07.asf", "07_01.amc") and reason


@st.composite
def mutated_archive(draw, members: dict[str, bytes]) -> tuple[str, bytes]:
    kind = draw(st.sampled_from(["zip", "zip-stored", "tar", "tar.gz", "tar.bz2", "tar.xz"]))
    buf = io.BytesIO()
    if kind.startswith("zip"):
        method = zipfile.ZIP_STORED if kind == "zip-stored" else zipfile.ZIP_DEFLATED
        with zipfile.ZipFile(buf, "w", method) as z:
            for n, d in members.items():
                z.writestr(n, d)
    else:
        mode = "w" if kind == "tar" else f"w:{kind.split('.')[1]}"
        with tarfile.open(fileobj=buf, mode=mode) as tf:
            for n, d in members.items():
                info = tarfile.TarInfo(n)
                info.size = len(d)
                tf.addfile(info, io.BytesIO(d))
    raw = bytearray(buf.getvalue())
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    for _ in range(rnd.randint(1, 4)):
        op = rnd.choice(["flip", "flip", "zero", "truncate", "insert"])
        i = rnd.randrange(len(raw))
        if op == "flip":
            raw[i] ^= 1 << rnd.randrange(8)
        elif op == "zero":
            raw[i : i + rnd.randint(1, 16)] = bytes(min(16, len(raw) - i))
        elif op == "truncate":
            del raw[i:]
        else:
            raw[i:i] = rnd.randbytes(rnd.randint(1, 8))
        if not raw:
            break
    suffix = "zip" if kind.startswith("zip") else kind
    return suffix, bytes(raw)


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_archives(tmp_path_factory, bvh_text, data):
    suffix, raw = data.draw(
        mutated_archive(
            {"m/a.bvh": bvh_text.encode(), "s/07.asf": ASF.encode(), "s/07_01.amc": AMC.encode()}
        )
    )
    p = tmp_path_factory.mktemp("arc") / f"a.{suffix}"
    p.write_bytes(raw)
    try:
        clips, errors = _convert_folder(p)
    except MocapFormatError as exc:
        assert str(exc).startswith(str(p))
        return
    for c in clips:
        assert np.all(np.isfinite(c.poses))
