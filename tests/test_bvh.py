"""BVH reader, forward kinematics and writer (core.mocap.bvh).

Hand-made fixtures in tests/data/bvh check the semantics against positions computed
by hand; bvhio (an independent parser) checks our FK on written and real files.
"""

from __future__ import annotations

import csv
import os
import random
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from core.errors import MocapFormatError
from core.mocap.bvh import (
    BvhMotion,
    bvh_end_site_positions,
    bvh_local_transforms,
    bvh_world_transforms,
    cmu_conversion_kind,
    cmu_reference_frame_likely,
    format_bvh,
    parse_bvh,
    read_bvh,
    read_bvh_any,
    write_bvh,
)
from core.mocap.sources import iter_source_files

FIXTURES = Path(__file__).parent / "data" / "bvh"
ZYX = FIXTURES / "zyx_tabs_lf.bvh"
ORDERS = FIXTURES / "orders_spaces_crlf.bvh"


def world_of(motion: BvhMotion) -> np.ndarray:
    return bvh_world_transforms(motion)[0]


# --------------------------------------------------------------------------- fixtures, by hand


def test_zyx_fixture_positions_by_hand():
    m = read_bvh(ZYX)
    assert m.skeleton.names == ["Hips", "Chest", "Leg"]
    assert m.skeleton.parents.tolist() == [-1, 0, 0]
    assert m.num_frames == 3 and m.frames.shape == (3, 12)
    assert m.frame_time == pytest.approx(0.0333333)
    pos, rot = bvh_world_transforms(m)
    idx, ends = bvh_end_site_positions(m, pos, rot)
    assert idx.tolist() == [1, 2]
    # frame 1: rest pose
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [0, 10, 0], [3, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(ends[0], [[0, 15, 0], [3, -8, 0]], atol=1e-12)
    # frame 2: root at (1,2,3), Rz(90); chest Rx(90)
    np.testing.assert_allclose(pos[1], [[1, 2, 3], [-9, 2, 3], [1, 5, 3]], atol=1e-12)
    np.testing.assert_allclose(ends[1], [[-9, 2, 8], [9, 5, 3]], atol=1e-12)
    # frame 3: root "Z Y X" = 90 0 90 -> Rz(90) @ Rx(90) (intrinsic, listed order); leg Ry(90).
    # The other composition order, Rx @ Rz, would put the chest at (-10, 0, 0).
    np.testing.assert_allclose(pos[2], [[0, 0, 0], [0, 0, 10], [0, 3, 0]], atol=1e-12)
    np.testing.assert_allclose(ends[2], [[0, 0, 15], [0, 3, -8]], atol=1e-12)
    np.testing.assert_allclose(
        rot[2, 0], Rotation.from_euler("ZX", [90, 90], degrees=True).as_matrix(), atol=1e-12
    )


def test_orders_crlf_fixture_positions_by_hand():
    """ZXY root, XYZ child, YZX grandchild with its own position channels; CRLF, spaces."""
    m = read_bvh(ORDERS)
    sk = m.skeleton
    assert sk.names == ["root", "a", "b"]
    assert sk.channels[0][3:] == ("Zrotation", "Xrotation", "Yrotation")
    assert sk.channels[2] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Yrotation",
        "Zrotation",
        "Xrotation",
    )
    assert m.frame_time == pytest.approx(0.0083333)
    assert m.num_frames == 2  # a blank line between frames is allowed
    assert m.frames[1, 0] == 1e-05 and m.frames[1, 1] == 0.0
    pos = world_of(m)
    idx, ends = bvh_end_site_positions(m)
    # frame 1: b's position channels (0, 1, 0) replace its offset -> same as the rest pose
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [0, 1, 0], [0, 2, 0]], atol=1e-12)
    np.testing.assert_allclose(ends[0], [[1, 2, 0]], atol=1e-12)
    # frame 2: root Rz90 Rx90, a Ry90 Rz90, b translated by (2, 0, 0) then Rz90
    np.testing.assert_allclose(pos[1], [[1e-5, 0, 0], [1e-5, 0, 1], [1e-5, 0, 3]], atol=1e-12)
    np.testing.assert_allclose(ends[1], [[1 + 1e-5, 0, 3]], atol=1e-12)
    # the "add" convention gives a different answer on this file (b has an OFFSET)
    added = bvh_world_transforms(m, position_mode="add")[0]
    assert np.abs(added[1, 2] - pos[1, 2]).max() > 0.5


def test_line_endings_and_indentation_do_not_matter():
    text = ZYX.read_bytes()
    base = parse_bvh(text)
    variants = [
        text.replace(b"\n", b"\r\n"),
        text.replace(b"\n", b"\r"),
        text.replace(b"\t", b"    ").replace(b"\n", b"  \n\n"),
        text.replace(b" ", b"\t"),
    ]
    for v in variants:
        m = parse_bvh(v)
        assert m.skeleton.names == base.skeleton.names
        np.testing.assert_array_equal(m.frames, base.frames)
        np.testing.assert_array_equal(m.skeleton.offsets, base.skeleton.offsets)


PARTIAL = """HIERARCHY
root base {
OFFSET 1 2 3
CHANNELS 1 Yposition
JOINT knee {
OFFSET 0 -1 0
CHANNELS 1 xrotation
JOINT fixed
{
OFFSET 0 0 1
CHANNELS 0
End Site tip
{
OFFSET 0 0 1
}
}
}
}
MOTION
Frames: 1
Frame Time: 1e-2
5 90
"""


def test_partial_channels_braces_on_name_line_and_case():
    m = parse_bvh(PARTIAL)
    sk = m.skeleton
    assert sk.names == ["base", "knee", "fixed"]
    assert sk.channels == [("Yposition",), ("Xrotation",), ()]
    assert sk.num_channels == 2
    pos = world_of(m)
    # root: OFFSET (1, 2, 3) with Y replaced by 5; knee Rx(90) turns fixed's (0,0,1) to (0,-1,0)
    np.testing.assert_allclose(pos[0], [[1, 5, 3], [1, 4, 3], [1, 3, 3]], atol=1e-12)
    np.testing.assert_allclose(bvh_end_site_positions(m)[1][0], [[1, 2, 3]], atol=1e-12)
    np.testing.assert_allclose(
        bvh_world_transforms(m, position_mode="add")[0][0, 0], [1, 7, 3], atol=1e-12
    )
    trans, rots = bvh_local_transforms(m)
    np.testing.assert_allclose(trans[0, 0], [1, 5, 3])
    np.testing.assert_allclose(rots[0, 2], np.eye(3))


def test_channel_accessor_and_names_with_spaces():
    m = parse_bvh(PARTIAL.replace("JOINT knee {", "JOINT left knee {"))
    assert m.skeleton.names[1] == "left_knee"  # joined with '_', as Blender does
    np.testing.assert_array_equal(m.channel("left_knee", "Xrotation"), [90.0])
    with pytest.raises(KeyError, match="Zrotation"):
        m.channel("base", "Zrotation")
    with pytest.raises(KeyError, match="nope"):
        m.skeleton.index("nope")


def test_zero_frames_and_no_trailing_newline():
    head = ZYX.read_text().split("MOTION")[0]
    m = parse_bvh(head + "MOTION\nFrames: 0\nFrame Time: 0.01")
    assert m.frames.shape == (0, 12)
    assert world_of(m).shape == (0, 3, 3)
    m = parse_bvh(ZYX.read_text().rstrip("\n"))
    assert m.num_frames == 3


def test_reference_frame_option():
    m = read_bvh(ZYX)
    d = m.drop_first_frame()
    assert d.num_frames == 2 and m.num_frames == 3
    np.testing.assert_array_equal(d.frames, m.frames[1:])
    s = read_bvh(ZYX, skip_reference_frame=True)
    np.testing.assert_array_equal(s.frames, d.frames)
    empty = ZYX.read_text().split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.01\n"
    with pytest.raises(MocapFormatError, match="no reference frame"):
        parse_bvh(empty, skip_reference_frame=True)
    assert cmu_conversion_kind(m.skeleton) is None
    assert not cmu_reference_frame_likely(m)


def test_extra_frame_lines_policy():
    text = ZYX.read_text() + "9 9 9 0 0 0 0 0 0 0 0 0\n"
    with pytest.raises(MocapFormatError, match="more frame lines") as exc:
        parse_bvh(text, "x.bvh")
    assert exc.value.line == 31 and str(exc.value).startswith("x.bvh:31: ")
    assert parse_bvh(text, extra_frames="drop").num_frames == 3
    kept = parse_bvh(text, extra_frames="keep")
    assert kept.num_frames == 4 and kept.frames[3, 0] == 9
    # dropped lines are not even parsed
    assert parse_bvh(ZYX.read_text() + "junk\n", extra_frames="drop").num_frames == 3
    with pytest.raises(ValueError):
        parse_bvh(text, extra_frames="sometimes")


# --------------------------------------------------------------------------- malformed input

GOOD = ZYX.read_text()  # 30 lines; MOTION on 25, Frames 26, Frame Time 27, frames 28-30


def _replace_line(text: str, lineno: int, new: str) -> str:
    lines = text.split("\n")
    lines[lineno - 1] = new
    return "\n".join(lines)


def _delete_line(text: str, lineno: int) -> str:
    lines = text.split("\n")
    del lines[lineno - 1]
    return "\n".join(lines)


MALFORMED = [
    ("empty", "", 1, "empty file"),
    ("not bvh", "hello world\n", 1, "HIERARCHY"),
    ("no root", "HIERARCHY\nJOINT x\n", 2, "ROOT"),
    ("truncated file", GOOD[: GOOD.index("1 2 3 90") + 8], 29, "truncated"),
    ("fewer frame lines", "\n".join(GOOD.split("\n")[:29]) + "\n", 30, "truncated"),
    ("wrong channel count", _replace_line(GOOD, 29, "1 2 3 90 0 0 0 0 90 0 0"), 29, "found 11"),
    ("too many values", _replace_line(GOOD, 28, "0 " * 13), 28, "found 13"),
    ("non-numeric value", _replace_line(GOOD, 29, "1 2 3 90 0 0 0 0 abc 0 0 0"), 29, "'a'"),
    ("bad number", _replace_line(GOOD, 30, "0 0 0 90 0 90 0 0 0 0 9.0.1 0"), 30, "9.0.1"),
    ("nan", _replace_line(GOOD, 30, "0 0 0 90 0 90 0 0 0 0 nan 0"), 30, "character"),
    ("overflow", _replace_line(GOOD, 30, "0 0 0 90 0 90 0 0 0 0 1e999 0"), 30, "not finite"),
    ("missing close brace", _delete_line(GOOD, 23), 24, "missing '}'"),
    ("missing open brace", _delete_line(GOOD, 7), 7, "'{'"),
    (
        "unknown keyword",
        _replace_line(GOOD, 9, "\t\tCHANNELZ 3 Zrotation Yrotation Xrotation"),
        9,
        "unknown keyword 'CHANNELZ'",
    ),
    (
        "unknown channel",
        _replace_line(GOOD, 9, "\t\tCHANNELS 3 Zrotation Yrotation Wrotation"),
        9,
        "unknown channel 'Wrotation'",
    ),
    (
        "channel count too small",
        _replace_line(GOOD, 9, "\t\tCHANNELS 2 Zrotation Yrotation Xrotation"),
        9,
        "unknown keyword 'Xrotation'",
    ),
    (
        "channel listed twice",
        _replace_line(GOOD, 9, "\t\tCHANNELS 3 Zrotation Zrotation Xrotation"),
        9,
        "twice",
    ),
    ("offset non-numeric", _replace_line(GOOD, 8, "\t\tOFFSET 0 ten 0"), 8, "'ten'"),
    ("offset short", _replace_line(GOOD, 8, "\t\tOFFSET 0 10"), 9, "'CHANNELS'"),
    ("missing offset", _delete_line(GOOD, 17), 22, "no OFFSET"),
    ("negative frame count", _replace_line(GOOD, 26, "Frames: -3"), 26, "negative frame count"),
    ("frame count not int", _replace_line(GOOD, 26, "Frames: 3.5"), 26, "frame count"),
    ("missing Frames", _delete_line(GOOD, 26), 26, "'Frames:'"),
    ("zero frame time", _replace_line(GOOD, 27, "Frame Time: 0"), 27, "positive"),
    ("missing MOTION", GOOD.split("MOTION")[0], 24, "missing MOTION"),
    ("text instead of MOTION", _replace_line(GOOD, 25, "MOTIONS"), 25, "'MOTIONS'"),
    ("second root", GOOD.replace("MOTION", "ROOT X", 1), 25, "more than one ROOT"),
    ("duplicate joint", GOOD.replace("JOINT Leg", "JOINT Chest"), 15, "duplicate joint name"),
    ("nameless joint", GOOD.replace("JOINT Leg", "JOINT"), 15, "without a name"),
    ("End without Site", GOOD.replace("End Site", "End Sit", 1), 10, "End Site"),
    ("junk after frame time", _replace_line(GOOD, 27, "Frame Time: 0.1 0 0"), 27, "after Frame"),
    ("channels above six", _replace_line(GOOD, 9, "\t\tCHANNELS 7 Zrotation"), 9, "0..6"),
]


@pytest.mark.parametrize(
    "text,line,fragment", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED]
)
def test_malformed_input_names_file_and_line(text, line, fragment):
    with pytest.raises(MocapFormatError) as exc:
        parse_bvh(text, "bad.bvh")
    assert exc.value.source == "bad.bvh"
    assert exc.value.line == line, str(exc.value)
    assert str(exc.value).startswith(f"bad.bvh:{line}: ")
    assert fragment in str(exc.value)


def test_read_errors_name_the_path(tmp_path):
    p = tmp_path / "broken.bvh"
    p.write_text(_replace_line(GOOD, 29, "1 2 3"))
    with pytest.raises(MocapFormatError, match=r"broken\.bvh:29: "):
        read_bvh(p)
    with pytest.raises(MocapFormatError, match="no such file"):
        list(read_bvh_any(tmp_path / "missing.bvh"))
    with pytest.raises(MocapFormatError, match="cannot read"):
        read_bvh(tmp_path)


_BASE = ORDERS.read_bytes()


@st.composite
def mutated_bvh(draw) -> bytes:
    """A valid small BVH with 1-4 random edits, or (1 in 10) random bytes.

    Positions come from a drawn seed so edits land uniformly over the file (hypothesis'
    own integers favour small values, i.e. the first bytes).
    """
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=300))
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    data = bytearray(_BASE)
    for _ in range(rnd.randint(1, 4)):
        op = rnd.choice(["delete", "insert", "replace", "truncate", "dup", "swap"])
        n = len(data)
        if n == 0:
            break
        i = rnd.randrange(n)
        if op == "delete":
            del data[i : i + rnd.randint(1, 8)]
        elif op == "insert":
            if rnd.random() < 0.5:
                data[i:i] = rnd.randbytes(rnd.randint(1, 6))
            else:
                data[i:i] = rnd.choice([b"{", b"}", b" ", b"\n", b"\r", b"-", b".", b"e", b"9"])
        elif op == "replace":
            data[i] = rnd.randrange(256)
        elif op == "truncate":
            del data[i:]
        else:
            lines = bytes(data).split(b"\n")
            a = rnd.randrange(len(lines))
            if op == "dup":
                lines.insert(a, lines[a])
            else:
                toks = lines[a].split()
                if len(toks) >= 2:
                    x, y = rnd.randrange(len(toks)), rnd.randrange(len(toks))
                    toks[x], toks[y] = toks[y], toks[x]
                    lines[a] = b" ".join(toks)
            data = bytearray(b"\n".join(lines))
    return bytes(data)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_bvh())
def test_fuzz_only_mocap_format_error_escapes(data):
    try:
        m = parse_bvh(data, "fuzz.bvh")
    except MocapFormatError as exc:
        assert exc.source == "fuzz.bvh" and exc.line is not None and exc.line >= 1
        return
    assert m.frames.shape == (m.num_frames, m.skeleton.num_channels)
    assert np.all(np.isfinite(m.frames))
    assert len(set(m.skeleton.names)) == m.skeleton.num_joints
    with np.errstate(all="ignore"):
        pos, _ = bvh_world_transforms(m)
        bvh_end_site_positions(m)
    assert pos.shape == (m.num_frames, m.skeleton.num_joints, 3)


# --------------------------------------------------------------------------- writer


def random_skeleton(rng: np.random.Generator, n: int):
    # parents: any earlier joint, so the input order is generally NOT depth-first
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, n)])
    names = [f"j{j}_{rng.integers(1000)}" for j in range(n)]
    offsets = rng.normal(0, 0.3, (n, 3))
    offsets[0] = rng.normal(0, 1, 3)  # the root's rest position, written as 0 by default
    is_leaf = [not np.any(parents == j) for j in range(n)]
    end_sites = [rng.normal(0, 0.1, 3) if leaf and rng.random() < 0.7 else None for leaf in is_leaf]
    return names, parents, offsets, end_sites


def reference_fk(parents, offsets, root_positions, rotations):
    """Plain loop FK in the writer's input frame (metres), independent of the reader."""
    F, J = rotations.shape[:2]
    pos = np.zeros((F, J, 3))
    wr = np.zeros((F, J, 3, 3))
    for j in range(J):
        p = parents[j]
        if p < 0:
            pos[:, j], wr[:, j] = root_positions, rotations[:, j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,b->fa", wr[:, p], offsets[j])
            wr[:, j] = wr[:, p] @ rotations[:, j]
    return pos


def random_rotations(rng, F, J, gimbal=True):
    rots = Rotation.random(F * J, random_state=int(rng.integers(1 << 31))).as_matrix()
    rots = rots.reshape(F, J, 3, 3)
    if gimbal:  # exact gimbal lock for every rotation order in a few frames
        rots[0, :] = Rotation.from_euler("ZYX", [30, 90, 10], degrees=True).as_matrix()
        rots[1, :] = Rotation.from_euler("XYZ", [0, -90, 45], degrees=True).as_matrix()
        rots[2, :] = Rotation.from_euler("YXZ", [10, 90, 0], degrees=True).as_matrix()
        rots[3, :] = np.eye(3)
    return rots


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ", "XZY", "YXZ", "YZX"])
@pytest.mark.parametrize("scale", [1.0, 100.0])
def test_round_trip_random_hierarchies(tmp_path, order, scale):
    rng = np.random.default_rng(abs(hash((order, scale))) % 2**32)
    for trial in range(3):
        J, F = int(rng.integers(1, 12)), int(rng.integers(4, 30))
        names, parents, offsets, ends = random_skeleton(rng, J)
        root = rng.normal(0, 2, (F, 3))
        rots = random_rotations(rng, F, J)
        path = tmp_path / f"rt_{order}_{trial}.bvh"
        write_bvh(path, names, parents, offsets, ends, root, rots, 1 / 120, order, scale)
        m = read_bvh(path)
        assert m.num_frames == F and m.frame_time == pytest.approx(1 / 120, rel=1e-8)
        assert sorted(m.skeleton.names) == sorted(names)
        assert m.skeleton.channels[0][:3] == ("Xposition", "Yposition", "Zposition")
        assert all(c[-3:] == tuple(f"{a}rotation" for a in order) for c in m.skeleton.channels)
        perm = [names.index(n) for n in m.skeleton.names]  # file order is depth-first
        want = reference_fk(parents, offsets, root, rots)[:, perm]
        got = world_of(m) / scale
        np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)
        # End Sites: given ones come back, leaves without one get a zero End Site
        for k, j in enumerate(perm):
            e = m.skeleton.end_sites[k]
            if ends[j] is not None:
                np.testing.assert_allclose(e / scale, ends[j], atol=1e-8)
        idx, world_ends = bvh_end_site_positions(m)
        for k, jk in enumerate(idx):
            j = perm[jk]
            if ends[j] is not None:
                R = reference_world_rot(parents, rots, j)
                np.testing.assert_allclose(
                    world_ends[:, k] / scale, want[:, jk] + R @ ends[j], atol=1e-6
                )


def reference_world_rot(parents, rots, j):
    chain = []
    while j >= 0:
        chain.append(j)
        j = parents[j]
    R = np.broadcast_to(np.eye(3), rots.shape[:1] + (3, 3))
    for k in reversed(chain):
        R = R @ rots[:, k]
    return R


def test_writer_layout_and_continuity():
    names, parents = ["Hips", "Spine", "LeftLeg", "Head"], [-1, 0, 0, 1]
    offsets = np.array([[0, 0.9, 0], [0, 0.1, 0], [0.1, -0.1, 0], [0, 0.3, 0]])
    F = 50
    ang = np.linspace(0, 720, F)  # two full turns about Y: angles must not jump by 360
    rots = np.tile(np.eye(3), (F, 4, 1, 1))
    rots[:, 0] = Rotation.from_euler("Y", ang[:, None], degrees=True).as_matrix()
    text = format_bvh(names, parents, offsets, None, np.zeros((F, 3)), rots, 1 / 30, unit_scale=100)
    lines = text.split("\n")
    assert lines[:5] == [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "\tOFFSET 0.0 0.0 0.0",
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
    ]
    assert "\tJOINT Spine" in lines and "\t\tJOINT Head" in lines
    assert "\t\tOFFSET 10.0 -10.0 0.0" in lines  # LeftLeg, centimetres
    assert text.count("End Site") == 2  # both leaves
    assert "Frames: 50" in lines and "Frame Time: 0.0333333333" in lines
    m = parse_bvh(text)
    assert m.skeleton.names == ["Hips", "Spine", "Head", "LeftLeg"]  # depth-first
    z, y, x = (m.channel("Hips", f"{a}rotation") for a in "ZYX")
    # continuous although it spins twice about Y (scipy alone flips Z and X by 180 and
    # keeps |Y| <= 90); 720 / 49 degrees per frame
    assert np.abs(np.diff(np.c_[z, y, x], axis=0)).max() < 15
    assert abs(y[-1] - y[0]) > 700 or abs(z[-1] - z[0]) > 700 or abs(x[-1] - x[0]) > 700
    world = Rotation.from_euler("ZYX", np.c_[z, y, x], degrees=True).as_matrix()
    np.testing.assert_allclose(world, rots[:, 0], atol=1e-7)  # 6 decimals of a degree
    assert "-0.000000" not in text
    # the rest root position is kept when asked
    t2 = format_bvh(
        names, parents, offsets, None, np.zeros((1, 3)), rots[:1], 0.1, zero_root_offset=False
    )
    assert "\tOFFSET 0.0 0.9 0.0" in t2.split("\n")


BAD_WRITES = [
    ("duplicate", dict(names=["a", "b", "a"]), "'a'"),
    ("empty name", dict(names=["a", "", "c"]), "joint 1"),
    ("whitespace", dict(names=["a", "left arm", "c"]), "'left arm'"),
    ("brace", dict(names=["a", "b{", "c"]), "'b{'"),
    ("root not first", dict(parents=[0, -1, 1]), "'a'"),
    ("parent later", dict(parents=[-1, 2, 0]), "'b'"),
    ("not rotation", dict(scale_rot=(0, 2, 2.0)), "joint 'c', frame 0"),
    ("reflection", dict(scale_rot=(1, 1, -1.0)), "joint 'b', frame 1"),
    ("nan rotation", dict(scale_rot=(1, 0, np.nan)), "joint 'a', frame 1"),
    ("bad order", dict(order="ZZY"), "rotation_order"),
    ("bad channels", dict(channels="rotations-only"), "channels"),
    ("bad shape", dict(root=np.zeros((2, 2))), "root_positions"),
    ("bad frame time", dict(frame_time=0.0), "frame_time"),
]


@pytest.mark.parametrize(
    "change,fragment", [b[1:] for b in BAD_WRITES], ids=[b[0] for b in BAD_WRITES]
)
def test_writer_rejects_bad_input_naming_the_joint(tmp_path, change, fragment):
    F = 2
    rots = np.tile(np.eye(3), (F, 3, 1, 1))
    if "scale_rot" in change:
        f, j, s = change["scale_rot"]
        rots[f, j] = rots[f, j] * s
    args = dict(
        names=change.get("names", ["a", "b", "c"]),
        parents=change.get("parents", [-1, 0, 1]),
        offsets=np.ones((3, 3)),
        end_sites=None,
        root_positions=change.get("root", np.zeros((F, 3))),
        local_rotations=rots,
        frame_time=change.get("frame_time", 0.1),
        rotation_order=change.get("order", "ZYX"),
        channels=change.get("channels", "all-three-rotations"),
    )
    path = tmp_path / "out.bvh"
    path.write_text("previous export")
    with pytest.raises(ValueError) as exc:
        write_bvh(path, **args)
    assert fragment in str(exc.value)
    assert path.read_text() == "previous export"  # untouched on failure
    assert os.listdir(tmp_path) == ["out.bvh"]  # no temporary file left behind


def test_write_is_atomic_and_replaces(tmp_path):
    rots = np.tile(np.eye(3), (3, 2, 1, 1))
    path = tmp_path / "pose.bvh"
    path.write_text("old")
    out = write_bvh(path, ["a", "b"], [-1, 0], np.ones((2, 3)), None, np.zeros((3, 3)), rots, 0.1)
    assert out == path and read_bvh(path).num_frames == 3
    assert os.listdir(tmp_path) == ["pose.bvh"]


# --------------------------------------------------------------------------- against bvhio


def bvhio_world_positions(path: Path, names: list[str], frames: list[int]) -> np.ndarray:
    bvhio = pytest.importorskip("bvhio")
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    assert [j.Name for j, _, _ in layout] == names
    out = []
    for f in frames:
        root.loadPose(f)
        out.append([list(j.PositionWorld) for j, _, _ in layout])
    return np.array(out, dtype=np.float64)


@pytest.mark.parametrize("fixture", [ZYX, ORDERS], ids=["zyx", "orders"])
def test_fixtures_agree_with_bvhio(fixture):
    m = read_bvh(fixture)
    frames = list(range(m.num_frames))
    theirs = bvhio_world_positions(fixture, m.skeleton.names, frames)
    np.testing.assert_allclose(world_of(m)[frames], theirs, atol=1e-4)


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ"])
def test_written_file_agrees_with_bvhio(tmp_path, order):
    rng = np.random.default_rng(7)
    names, parents, offsets, ends = random_skeleton(rng, 15)
    F = 12
    root = rng.normal(0, 1, (F, 3))
    rots = random_rotations(rng, F, 15)
    path = tmp_path / "w.bvh"
    write_bvh(path, names, parents, offsets, ends, root, rots, 1 / 60, order, 100.0)
    m = read_bvh(path)
    frames = [0, 1, 2, 5, 11]
    theirs = bvhio_world_positions(path, m.skeleton.names, frames)
    ours = world_of(m)[frames]
    np.testing.assert_allclose(ours, theirs, atol=1e-4 * 100)  # 1e-4 m, in centimetres
    perm = [names.index(n) for n in m.skeleton.names]
    want = reference_fk(parents, offsets, root, rots)[frames][:, perm] * 100
    np.testing.assert_allclose(theirs, want, atol=1e-2)  # bvhio is float32


# --------------------------------------------------------------------------- real CMU data


def _first_member(archive: Path):
    for sf in iter_source_files(archive, suffixes=(".bvh",)):
        return sf
    pytest.skip(f"no .bvh in {archive}")


@pytest.mark.parametrize(
    "archive,kind", [("cmu-bvh-mb2.tar.xz", "mb2"), ("cmu-bvh-daz.tar.xz", "daz")]
)
def test_real_cmu_file_agrees_with_bvhio(cmu_data, tmp_path, archive, kind):
    path = cmu_data / archive
    if not path.is_file():
        pytest.skip(f"{path} not present")
    sf = _first_member(path)
    full = parse_bvh(sf.data, sf.label)
    # bvhio is slow on long takes: compare on the file's first 300 frames, kept verbatim
    lines = sf.data.split(b"\n")
    k = next(i for i, ln in enumerate(lines) if ln.strip().startswith(b"Frames:"))
    n = min(300, full.num_frames)
    local = tmp_path / Path(sf.relpath).name
    local.write_bytes(b"\n".join(lines[:k] + [b"Frames: %d" % n] + lines[k + 1 : k + 2 + n]))
    m = read_bvh(local)
    np.testing.assert_array_equal(m.frames, full.frames[:n])
    assert cmu_conversion_kind(m.skeleton) == kind
    assert cmu_reference_frame_likely(m)
    frames = [0, 1, n // 2, n - 1]
    theirs = bvhio_world_positions(local, m.skeleton.names, frames)
    scale = np.abs(theirs).max()  # bvhio computes in float32: tolerance relative to size
    np.testing.assert_allclose(world_of(m)[frames], theirs, atol=max(1e-4, 2e-6 * scale))


def test_read_real_mb2_archive_frame_counts(cmu_data):
    archive = cmu_data / "cmu-bvh-mb2.tar.xz"
    if not archive.is_file():
        pytest.skip(f"{archive} not present")
    with open(cmu_data / "SOURCES.tsv", newline="") as fh:
        expected = {
            r["file"]: int(r["frames"])
            for r in csv.DictReader(fh, delimiter="\t")
            if r["file"].startswith("bvh_mb2/")
        }
    got = {}
    for m in read_bvh_any(archive):
        assert m.source.startswith(str(archive) + ":")
        assert m.skeleton.num_joints == 31 and m.frames.shape[1] == 96
        assert cmu_conversion_kind(m.skeleton) == "mb2" and cmu_reference_frame_likely(m)
        got[m.relpath] = m.num_frames
    assert len(got) == 15
    assert got == expected


def test_read_bvh_any_folder_and_zip(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.bvh").write_bytes(ZYX.read_bytes())
    (tmp_path / "notes.txt").write_text("ignored")
    with zipfile.ZipFile(tmp_path / "pack.zip", "w") as zf:
        zf.writestr("inner/b.bvh", ORDERS.read_bytes())
        zf.writestr("inner/bad.bvh", GOOD.replace("Frames: 3", "Frames: 4"))
    got = {}
    with pytest.raises(MocapFormatError, match=r"pack\.zip:inner/bad\.bvh:31: .*truncated"):
        for m in read_bvh_any(tmp_path):
            got[m.relpath] = m.num_frames
    assert got == {"pack.zip/inner/b.bvh": 2}  # members of the zip come first (sorted paths)
    assert [m.num_frames for m in read_bvh_any(tmp_path / "sub" / "a.bvh")] == [3]


def test_a_byte_order_mark_is_ignored():
    text = (
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
        "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n"
    )
    a = parse_bvh(text)
    b = parse_bvh("\ufeff" + text)
    c = parse_bvh(b"\xef\xbb\xbf" + text.encode())
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_array_equal(a.frames, c.frames)
