"""BVH export of the character (core.retarget.export), clip conversion, and atomic writes (core.util.fileio)."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest
import synth

import core.util.fileio as fileio
from core.body.kinematics import forward_batch
from core.data.convert import convert_clip
from core.errors import MocapFormatError
from core.mocap.bvh import read_bvh
from core.retarget.export import write_character_bvh
from core.retarget.retarget import bvh_to_poses
from core.util.fileio import atomic_open, atomic_write_bytes, atomic_write_text


@pytest.fixture(scope="module")
def X(ch):
    return synth.random_poses(ch, np.random.default_rng(21), 24)


def leftovers(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# --------------------------------------------------------------------------- export


def test_character_bvh_layout(ch, X, tmp_path):
    path = write_character_bvh(tmp_path / "a.bvh", ch, X, fps=30)
    m = read_bvh(path)
    sk = m.skeleton
    assert sk.names == [j.bvh_name for j in ch.joints]  # the character's order is depth-first
    assert sk.parents.tolist() == ch.parents.tolist()
    assert sk.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Yrotation",
        "Xrotation",
    )
    assert all(c == ("Zrotation", "Yrotation", "Xrotation") for c in sk.channels[1:])
    np.testing.assert_array_equal(sk.offsets[0], 0)  # root offset zero: add/replace readers agree
    for j, jt in enumerate(ch.joints[1:], start=1):
        np.testing.assert_allclose(sk.offsets[j], jt.offset * 100, atol=1e-6)  # centimetres
    leaves = [j for j in range(ch.n_joints) if not ch.children(j)]
    for j in leaves:
        np.testing.assert_allclose(sk.end_sites[j], ch.joints[j].bone * 100, atol=1e-6)
    assert m.num_frames == 24 and m.frame_time == pytest.approx(1 / 30)
    np.testing.assert_allclose(m.frames[:, :3], X[:, :3] * 100, atol=1e-6)
    # rigid joints carry zero rotations
    for j, jt in enumerate(ch.joints):
        if jt.kind == "rigid":
            cols = m.frames[:, 6 + 3 * (j - 1) : 6 + 3 * j]
            np.testing.assert_array_equal(cols, 0)


def test_exported_file_has_the_usual_permissions(ch, X, tmp_path):
    """Not mkstemp's 0600 (was: exports unreadable to other users and tools)."""
    umask = os.umask(0)
    os.umask(umask)
    path = write_character_bvh(tmp_path / "p.bvh", ch, X[:2])
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    os.chmod(path, 0o644)
    write_character_bvh(path, ch, X[:3])  # overwriting keeps the file's mode
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_single_pose_export(ch, X, tmp_path):
    m = read_bvh(write_character_bvh(tmp_path / "one.bvh", ch, X[3], unit="m"))
    assert m.num_frames == 1
    Y, _ = bvh_to_poses(m, ch)
    assert np.abs(forward_batch(ch, Y) - forward_batch(ch, X[3:4])).max() < 1e-6


def test_euler_angles_are_continuous_in_time(ch, tmp_path):
    """A slow spin must not jump by 360 degrees between frames (tools interpolate curves)."""
    X = np.zeros((90, ch.n_pose))
    X[:, 1] = 1.0
    X[:, 4] = np.linspace(0, 4 * np.pi, 90)  # two turns about y
    m = read_bvh(write_character_bvh(tmp_path / "spin.bvh", ch, X))
    assert np.abs(np.diff(m.frames[:, 3:6], axis=0)).max() < 20


@pytest.mark.parametrize(
    "bad,words",
    [
        (lambda X: X[:, :-1], "numbers"),
        (lambda X: np.where(np.arange(X.shape[1]) == 7, np.nan, X), "NaN"),
    ],
)
def test_bad_poses_write_nothing(ch, X, tmp_path, bad, words):
    out = tmp_path / "keep.bvh"
    out.write_text("old")
    with pytest.raises(ValueError, match=words):
        write_character_bvh(out, ch, bad(X))
    assert out.read_text() == "old" and leftovers(tmp_path) == []


def test_bad_unit(ch, X, tmp_path):
    with pytest.raises(ValueError, match="unit"):
        write_character_bvh(tmp_path / "u.bvh", ch, X, unit="inch")
    assert not (tmp_path / "u.bvh").exists()


def test_bvh_write_failing_at_the_rename_keeps_the_old_file(ch, X, tmp_path, monkeypatch):
    out = tmp_path / "keep.bvh"
    out.write_text("old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_character_bvh(out, ch, X)
    assert out.read_text() == "old" and leftovers(tmp_path) == []


# --------------------------------------------------------------------------- convert


@pytest.fixture
def amc_folder(ch, X, tmp_path):
    (tmp_path / "77.asf").write_text(synth.character_asf(ch))
    (tmp_path / "77_01.amc").write_text(synth.character_amc(ch, X))
    return tmp_path


def test_convert_amc_and_bvh(ch, X, amc_folder):
    out = amc_folder / "out.bvh"
    assert convert_clip(amc_folder / "77_01.amc", out, ch=ch) == 24
    m = read_bvh(out)
    assert m.fps == pytest.approx(120.0)  # AMC carries no rate: CMU's 120 Hz
    Y, _ = bvh_to_poses(m, ch)
    assert np.abs(forward_batch(ch, Y) - forward_batch(ch, X)).max() < 1e-6
    # BVH -> BVH, resampled and in metres
    out2 = amc_folder / "out30.bvh"
    assert convert_clip(out, out2, fps=30, unit="m", ch=ch) == 6
    m2 = read_bvh(out2)
    assert m2.fps == pytest.approx(30.0)
    Y2, _ = bvh_to_poses(m2, ch)
    assert np.abs(forward_batch(ch, Y2) - forward_batch(ch, X[::4])).max() < 1e-5
    # asking for more frames than the source has keeps the source rate
    assert convert_clip(out, amc_folder / "o.bvh", fps=240, ch=ch) == 24


def test_convert_finds_or_is_told_the_asf(ch, X, amc_folder):
    (amc_folder / "99_01.amc").write_text((amc_folder / "77_01.amc").read_text())
    assert convert_clip(amc_folder / "99_01.amc", amc_folder / "o.bvh", ch=ch) == 24  # the only ASF
    (amc_folder / "55.asf").write_text((amc_folder / "77.asf").read_text())
    with pytest.raises(MocapFormatError, match="several ASF") as ei:
        convert_clip(amc_folder / "99_01.amc", amc_folder / "o.bvh", ch=ch)
    assert ei.value.source.endswith("99_01.amc")
    n = convert_clip(
        amc_folder / "99_01.amc", amc_folder / "o.bvh", asf=str(amc_folder / "55.asf"), ch=ch
    )
    assert n == 24
    assert convert_clip(amc_folder / "77_01.amc", amc_folder / "o.bvh", ch=ch) == 24  # by prefix


def test_convert_bad_inputs(ch, amc_folder):
    for name, text, words in [
        ("x.txt", "hello", "expected an .amc or .bvh"),
        ("nothing.amc", None, "no such file"),
        ("77_02.amc", "1\nroot 1 2\n", "root has 2"),
    ]:
        src = amc_folder / name
        if text is not None:
            src.write_text(text)
        with pytest.raises(MocapFormatError, match=words) as ei:
            convert_clip(src, amc_folder / "o.bvh", ch=ch)
        assert name in str(ei.value)
    lonely = amc_folder / "sub"
    lonely.mkdir()
    (lonely / "12_01.amc").write_text("1\n")
    with pytest.raises(MocapFormatError, match="no ASF"):
        convert_clip(lonely / "12_01.amc", lonely / "o.bvh", ch=ch)
    assert not (amc_folder / "o.bvh").exists()


# --------------------------------------------------------------------------- core.util.fileio


def test_atomic_write_replaces_and_keeps_permissions(tmp_path):
    p = tmp_path / "f.txt"
    atomic_write_text(p, "one\n")
    assert p.read_text() == "one\n"
    os.chmod(p, 0o640)
    atomic_write_text(p, "two\n")
    assert p.read_text() == "two\n" and stat.S_IMODE(p.stat().st_mode) == 0o640
    atomic_write_bytes(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    new = tmp_path / "new.txt"
    atomic_write_text(new, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask  # not mkstemp's 0600
    assert leftovers(tmp_path) == []


def test_atomic_write_failing_mid_write_leaves_the_old_file(tmp_path):
    p = tmp_path / "session.json"
    p.write_text("precious")
    with pytest.raises(RuntimeError), atomic_open(p) as fh:
        fh.write("half of the new")
        fh.flush()
        raise RuntimeError("crash mid-write")
    assert p.read_text() == "precious" and leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["fsync", "replace"])
def test_atomic_write_failing_in_the_system_calls(tmp_path, monkeypatch, where):
    p = tmp_path / "model.npz"
    p.write_bytes(b"old")

    def boom(*a, **kw):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(fileio.os, where, boom)
    with pytest.raises(OSError):
        atomic_write_bytes(p, b"new" * 1000)
    assert p.read_bytes() == b"old" and leftovers(tmp_path) == []


def test_atomic_open_refuses_other_modes(tmp_path):
    with pytest.raises(ValueError), atomic_open(tmp_path / "a", "a"):
        pass
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_into_a_missing_folder_names_the_file(tmp_path):
    target = tmp_path / "no" / "such" / "f.txt"
    with pytest.raises(FileNotFoundError) as ei:
        atomic_write_text(target, "x")
    assert ei.value.filename == str(target)  # not the temporary file's name
