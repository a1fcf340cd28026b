"""ASF/AMC readers (core.mocap.asf, core.mocap.amc) and the AMC -> character mapping.

The files are synthesised from the character (tests/synth.py): the AMC values are
the exact inverse of amc_to_poses, so reading them back must give the same joint
positions. Malformed files must raise MocapFormatError naming the file and line;
a fuzz test checks that nothing else ever escapes.
"""

from __future__ import annotations

import numpy as np
import pytest
import synth
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.body.kinematics import forward_batch
from core.body.skeleton import build_character
from core.errors import MocapFormatError
from core.mocap import amc as amc_mod
from core.mocap.amc import bind_amc, parse_amc
from core.mocap.asf import parse_asf
from core.retarget.retarget import amc_to_poses


@pytest.fixture(scope="module")
def asf_text(ch):
    return synth.character_asf(ch)


@pytest.fixture(scope="module")
def asf(asf_text):
    return parse_asf(asf_text, "synth.asf")


def read_poses(asf_skel, amc_text, ch, source="clip.amc"):
    amc = parse_amc(amc_text, source)
    return amc_to_poses(asf_skel, bind_amc(amc, asf_skel), ch)


def line_of(text: str, prefix: str, occurrence: int = 0) -> int:
    """1-based number of the ``occurrence``-th line starting with ``prefix``."""
    hits = [i + 1 for i, ln in enumerate(text.split("\n")) if ln.startswith(prefix)]
    return hits[occurrence]


# --------------------------------------------------------------------------- ASF


def test_synthetic_asf_is_cmu_shaped(ch, asf):
    assert len(asf.bones) == 30
    assert asf.length_unit == 0.45 and asf.angle_degrees
    assert asf.metres_per_unit == pytest.approx(0.056444, abs=1e-6)
    # 62 numbers per AMC frame, as in CMU files: root 6 + 56 bone dofs
    assert 6 + sum(len(b.dofs) for b in asf.bones.values()) == 62
    assert asf.bones["lhipjoint"].dofs == [] and asf.bones["lwrist"].dofs == ["ry"]
    assert asf.bones["lclavicle"].dofs == ["ry", "rz"] and asf.bones["lfoot"].dofs == ["rx", "rz"]
    assert asf.children["root"] == ["lhipjoint", "rhipjoint", "lowerback"]
    assert asf.parents["lthumb"] == "lwrist"
    for jt in ch.joints[1:]:
        b = asf.bones[jt.name]
        np.testing.assert_allclose(b.axis_matrix(), jt.frame, atol=1e-12, err_msg=jt.name)
        np.testing.assert_allclose(
            b.direction * b.length * asf.metres_per_unit, jt.bone, atol=1e-12, err_msg=jt.name
        )
    order = asf.topological_order()
    assert len(order) == 30
    assert all(
        order.index(asf.parents[b]) < order.index(b) for b in order if asf.parents[b] != "root"
    )


def test_build_character_from_one_asf_reproduces_the_character(ch, asf):
    built = build_character([asf])
    assert [j.name for j in built.joints] == [j.name for j in ch.joints]
    for a, b in zip(built.joints, ch.joints, strict=True):
        assert (a.parent, a.bvh_name, a.kind, a.axes) == (b.parent, b.bvh_name, b.kind, b.axes)
        np.testing.assert_allclose(a.offset, b.offset, atol=1e-12, err_msg=a.name)
        np.testing.assert_allclose(a.bone, b.bone, atol=1e-12, err_msg=a.name)
        np.testing.assert_allclose(a.frame, b.frame, atol=1e-12, err_msg=a.name)
    assert built.n_coords == 38


def test_asf_crlf_and_lf_parse_the_same(asf_text, asf):
    crlf = parse_asf(asf_text.replace("\n", "\r\n"), "crlf.asf")
    for name, b in asf.bones.items():
        c = crlf.bones[name]
        assert c.dofs == b.dofs and c.line == b.line
        np.testing.assert_array_equal(c.axis, b.axis)
        np.testing.assert_array_equal(c.direction, b.direction)


# --------------------------------------------------------------------------- AMC round trip


@pytest.mark.parametrize("newline", ["\n", "\r\n"], ids=["lf", "crlf"])
def test_amc_round_trip_gives_the_same_joint_positions(ch, asf, newline):
    rng = np.random.default_rng(3)
    X = synth.random_poses(ch, rng, 60)
    # rigid bones (toes, wrists, hands...) get random values: the character ignores them
    text = synth.character_amc(ch, X, rng, newline=newline)
    assert ("\r\n" in text) == (newline == "\r\n")
    amc = parse_amc(text, "rt.amc")
    assert amc.n_frames == 60 and amc.degrees
    np.testing.assert_array_equal(amc.frame_numbers, np.arange(1, 61))
    Y = amc_to_poses(asf, bind_amc(amc, asf), ch)
    err = np.abs(forward_batch(ch, Y) - forward_batch(ch, X)).max()
    assert err < 1e-6
    # the root translation is ASF units x 0.056444 m, not anything else
    np.testing.assert_allclose(Y[:, :3], X[:, :3], atol=1e-9)


def test_amc_keeps_frame_numbers_of_cropped_files(ch, asf):
    X = synth.random_poses(ch, np.random.default_rng(4), 5)
    amc = parse_amc(synth.character_amc(ch, X, first_frame=237), "crop.amc")
    np.testing.assert_array_equal(amc.frame_numbers, np.arange(237, 242))


def test_amc_with_fewer_digits_like_cmu_stays_within_a_millimetre(ch, asf):
    """CMU writes 6 significant digits; the mapping must not amplify that rounding."""
    X = synth.random_poses(ch, np.random.default_rng(5), 30)
    Y = read_poses(asf, synth.character_amc(ch, X, digits=6), ch)
    assert np.abs(forward_batch(ch, Y) - forward_batch(ch, X)).max() < 1e-3


def test_fast_and_slow_parse_paths_agree(ch, asf):
    rng = np.random.default_rng(6)
    X = synth.random_poses(ch, rng, 8)
    vals = synth.amc_values(ch, X)
    regular = synth.format_amc(vals)
    # irregular: frame 3 lists its bones in another order, frame 5 uses tabs
    order = list(synth.CMU_AMC_ORDER)
    shuffled = [order[0]] + list(rng.permutation(order[1:]))
    irregular = synth.format_amc(vals, frame_orders={3: shuffled})
    lines = irregular.split("\n")
    k = line_of(irregular, "5") + 2  # a bone line of frame 5
    lines[k - 1] = lines[k - 1].replace(" ", "\t")
    irregular = "\n".join(lines)

    body = regular.split("\n")[3:-1]
    assert amc_mod._parse_regular(body, 3, "r.amc", True) is not None  # fast path taken
    ibody = irregular.split("\n")[3:-1]
    assert amc_mod._parse_regular(ibody, 3, "i.amc", True) is None  # slow path needed

    fast = parse_amc(regular, "r.amc")
    slow_direct = amc_mod._parse_slow(body, 3, "r.amc", True)
    slow = parse_amc(irregular, "i.amc")
    for other in (slow_direct, slow):
        assert set(other.values) == set(fast.values)
        np.testing.assert_array_equal(other.frame_numbers, fast.frame_numbers)
        for name, v in fast.values.items():
            np.testing.assert_array_equal(other.values[name], v, err_msg=name)
        assert other.first_line == fast.first_line
    Y = amc_to_poses(asf, bind_amc(slow, asf), ch)
    assert np.abs(forward_batch(ch, Y) - forward_batch(ch, X)).max() < 1e-6


def test_bones_missing_from_every_frame_count_as_rest(ch, asf):
    X = synth.random_poses(ch, np.random.default_rng(7), 3)
    order = [b for b in synth.CMU_AMC_ORDER if b != "lradius"]
    Y = read_poses(asf, synth.format_amc(synth.amc_values(ch, X), order=order), ch)
    assert np.all(Y[:, 6 + ch.coords_of("lradius").start] == 0.0)


# --------------------------------------------------------------------------- malformed AMC


@pytest.fixture(scope="module")
def amc_text(ch):
    X = synth.random_poses(ch, np.random.default_rng(8), 4)
    return synth.character_amc(ch, X)


def expect_error(fn, source: str, line: int | None, *words: str) -> MocapFormatError:
    with pytest.raises(MocapFormatError) as ei:
        fn()
    err = ei.value
    assert err.source == source, str(err)
    assert err.line == line, str(err)
    assert str(err).startswith(f"{source}:{line}: " if line else f"{source}: ")
    for w in words:
        assert w in str(err), str(err)
    return err


def test_truncated_amc_names_the_last_line(amc_text):
    lines = amc_text.rstrip("\n").split("\n")
    cut = "\n".join(lines[:-10]) + "\n"  # the last frame loses 10 of its 29 bone lines
    n = len(lines) - 10
    expect_error(lambda: parse_amc(cut, "cut.amc"), "cut.amc", n, "truncated", "frame 4")


def test_amc_ending_after_a_frame_number(amc_text):
    text = amc_text + "5\n"
    n = len(text.rstrip("\n").split("\n"))
    expect_error(lambda: parse_amc(text, "f.amc"), "f.amc", n, "frame 5")


def test_amc_wrong_value_count_in_one_frame(amc_text):
    k = line_of(amc_text, "ltibia ", 2)
    lines = amc_text.split("\n")
    lines[k - 1] += " 1.5"
    text = "\n".join(lines)
    expect_error(lambda: parse_amc(text, "w.amc"), "w.amc", k, "ltibia", "2 values")


def test_amc_wrong_value_count_for_the_asf(amc_text, asf):
    text = "\n".join(ln + " 0" if ln.startswith("ltibia ") else ln for ln in amc_text.split("\n"))
    amc = parse_amc(text, "w.amc")  # consistent within the file: only the ASF can tell
    k = line_of(text, "ltibia ")
    expect_error(lambda: bind_amc(amc, asf), "w.amc", k, "ltibia", "2 values", "1 dofs")


def test_amc_non_numeric_value(amc_text):
    k = line_of(amc_text, "rhumerus ", 1)
    lines = amc_text.split("\n")
    parts = lines[k - 1].split()
    parts[2] = "12.x5"
    lines[k - 1] = " ".join(parts)
    expect_error(lambda: parse_amc("\n".join(lines), "n.amc"), "n.amc", k, "'12.x5'", "rhumerus")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_amc_non_finite_value(amc_text, bad):
    k = line_of(amc_text, "head ", 2)
    lines = amc_text.split("\n")
    lines[k - 1] = f"head 1 {bad} 3"
    expect_error(lambda: parse_amc("\n".join(lines), "n.amc"), "n.amc", k, "non-finite")


def test_amc_unknown_bone_bound_to_the_asf(amc_text, asf):
    text = amc_text.replace("lthumb ", "lpinky ")
    amc = parse_amc(text, "u.amc")
    k = line_of(text, "lpinky ")
    expect_error(lambda: bind_amc(amc, asf), "u.amc", k, "unknown bone 'lpinky'", "synth.asf")


def test_amc_bone_new_in_a_later_frame(amc_text):
    k = line_of(amc_text, "lthumb ", 2)
    lines = amc_text.split("\n")
    lines[k - 1] = lines[k - 1].replace("lthumb", "lpinky")
    expect_error(lambda: parse_amc("\n".join(lines), "u.amc"), "u.amc", k, "lpinky")


def test_amc_bone_twice_in_a_frame(amc_text):
    k = line_of(amc_text, "head ", 1)
    lines = amc_text.split("\n")
    lines.insert(k, lines[k - 1])
    expect_error(lambda: parse_amc("\n".join(lines), "d.amc"), "d.amc", k + 1, "twice")


def test_amc_without_frames_and_garbage_header():
    expect_error(
        lambda: parse_amc(":FULLY-SPECIFIED\n:DEGREES\n", "e.amc"), "e.amc", 3, "no frames"
    )
    expect_error(lambda: parse_amc(":DEGREES\nroot 1 2 3\n", "g.amc"), "g.amc", 2, "frame number")


def test_amc_frame_numbers_must_be_ascii_digits(amc_text):
    """'²'.isdigit() is True but int('²') raises ValueError (was not a MocapFormatError)."""
    for bad in ("²", "١"):
        text = amc_text.replace("\n2\n", f"\n{bad}\n")
        with pytest.raises(MocapFormatError):
            parse_amc(text, "s.amc")
        first = amc_text.replace("\n1\n", f"\n{bad}\n")
        expect_error(lambda t=first: parse_amc(t, "s.amc"), "s.amc", 4, "frame number")


def test_amc_root_without_six_values(amc_text, asf):
    text = "\n".join(
        " ".join(ln.split()[:4]) if ln.startswith("root ") else ln for ln in amc_text.split("\n")
    )
    amc = parse_amc(text, "r.amc")
    expect_error(lambda: bind_amc(amc, asf), "r.amc", line_of(text, "root "), "root has 3")


def test_amc_without_root_values(amc_text, asf):
    text = "\n".join(ln for ln in amc_text.split("\n") if not ln.startswith("root "))
    amc = parse_amc(text, "r.amc")
    expect_error(lambda: bind_amc(amc, asf), "r.amc", None, "no root")


# --------------------------------------------------------------------------- malformed ASF


def edit_asf(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old
    return text.replace(old, new, count)


def test_asf_bone_missing_end_before_the_next_begin(asf_text):
    # drop the 'end' of ltibia: found at the next 'begin' (lfoot's)
    start = asf_text.index("name ltibia")
    cut = asf_text.index("  end\n", start)
    text = asf_text[:cut] + asf_text[cut + len("  end\n") :]
    k = text[: text.index("name lfoot")].count("\n") - 1  # 'begin', 'id', 'name lfoot'
    expect_error(lambda: parse_asf(text, "e.asf"), "e.asf", k, "missing 'end'")


def test_asf_last_bone_missing_end(asf_text):
    i = asf_text.rindex("  end\n:hierarchy")
    text = asf_text[:i] + asf_text[i + len("  end\n") :]
    k = line_of(text, ":hierarchy")
    expect_error(lambda: parse_asf(text, "e.asf"), "e.asf", k, "missing 'end'")


def test_asf_file_ending_inside_a_bone(asf_text):
    text = asf_text[: asf_text.index("name rthumb")]
    n = len(text.split("\n"))
    expect_error(lambda: parse_asf(text, "e.asf"), "e.asf", n, "missing 'end'")


def test_asf_unknown_dof(asf_text):
    text = edit_asf(asf_text, "dof rx\n", "dof rx rw\n")
    k = line_of(text, "    dof rx rw")
    expect_error(lambda: parse_asf(text, "d.asf"), "d.asf", k, "unknown dof 'rw'")


def test_asf_dof_listed_twice(asf_text):
    text = edit_asf(asf_text, "dof rx ry rz", "dof rx rx rz")
    k = line_of(text, "    dof rx rx rz")
    expect_error(lambda: parse_asf(text, "d.asf"), "d.asf", k, "twice")


def test_asf_limits_count_must_match_dofs(asf_text):
    text = edit_asf(
        asf_text, "dof rx ry rz\n    limits (-180.0 180.0)", "dof rx ry\n    limits (-180.0 180.0)"
    )
    with pytest.raises(MocapFormatError, match="3 limits for 2 dofs") as ei:
        parse_asf(text, "l.asf")
    assert ei.value.source == "l.asf" and ei.value.line is not None


@pytest.mark.parametrize(
    "old,new,words",
    [
        ("order TX TY TZ RX RY RZ", "order TX TY TX RX RY RZ", ["bad root order"]),
        ("order TX TY TZ RX RY RZ", "order TX TY TZ RX RY", ["bad root order"]),
        ("  length 0.45", "  length -1", ["positive"]),
        ("  angle deg", "  angle grad", ["deg"]),
        ("direction 0.", "direction 1e300 1e300 0.", ["direction"]),
        ("direction 0.", "direction 0.x", ["direction", "non-numeric"]),
        ("     length 0.", "     length nan 0.", ["non-finite"]),
        ("     length 0.", "     length -0.", ["negative"]),
        ("  XYZ", "  XYQ", ["axis order"]),
        ("     id 3", "     weight 3", ["unknown bone field"]),
    ],
)
def test_asf_bad_values_name_their_line(asf_text, old, new, words):
    text = edit_asf(asf_text, old, new)
    k = text[: text.index(new)].count("\n") + 1
    expect_error(lambda: parse_asf(text, "b.asf"), "b.asf", k, *words)


def test_asf_duplicate_bone(asf_text):
    text = edit_asf(asf_text, "name rthumb", "name lthumb")
    k = text[: text.index("name lthumb", text.index("name lthumb") + 1)].count("\n") - 1  # begin
    expect_error(lambda: parse_asf(text, "b.asf"), "b.asf", k, "duplicate bone name 'lthumb'")


_CYCLE = [
    ("root lhipjoint rhipjoint lowerback", "root lhipjoint rhipjoint"),
    ("thorax lowerneck lclavicle rclavicle", "thorax lowerneck lclavicle rclavicle lowerback"),
]


@pytest.mark.parametrize(
    "edits,line_of_new,words",
    [
        ([("    lhand lfingers", "    lhand lfingerz")], True, ["unknown bone 'lfingerz'"]),
        ([("    lhand lfingers", "    lhand lfingers\n    rhand lfingers")], True, ["two parents"]),
        ([("    lfemur ltibia", "    lfemer ltibia")], True, ["unknown bone 'lfemer'"]),
        ([("    lhand lfingers\n", "")], False, ["'lfingers' is not in the hierarchy"]),
        (_CYCLE, False, ["cycle"]),  # lowerback -> upperback -> thorax -> lowerback
    ],
    ids=["unknown-child", "two-parents", "unknown-parent", "orphan", "cycle"],
)
def test_asf_bad_hierarchy(asf_text, edits, line_of_new, words):
    text = asf_text
    for old, new in edits:
        text = edit_asf(text, old, new)
    line = None
    if line_of_new:
        last = new.split("\n")[-1]
        line = text[: text.index(last, text.index(":hierarchy"))].count("\n") + 1
    expect_error(lambda: parse_asf(text, "h.asf"), "h.asf", line, *words)


def test_asf_without_sections(asf_text):
    expect_error(lambda: parse_asf(":version 1.10\n", "n.asf"), "n.asf", None, ":bonedata")
    text = asf_text[: asf_text.index(":hierarchy")]
    expect_error(lambda: parse_asf(text, "n.asf"), "n.asf", None, ":hierarchy")


def test_amc_of_a_non_cmu_asf_is_refused(ch, asf_text, amc_text):
    """A skeleton without one of the character's bones cannot map onto the character."""
    text = asf_text.replace("lradius", "lforearm")
    skel = parse_asf(text, "other.asf")
    amc = parse_amc(amc_text.replace("lradius", "lforearm"), "o.amc")
    expect_error(lambda: amc_to_poses(skel, bind_amc(amc, skel), ch), "other.asf", None, "lradius")


# --------------------------------------------------------------------------- fuzz

#: Characters that broke or could break a reader: unicode digits, control characters,
#: line separators Python's str.split() honours, and number spellings float() accepts.
_TRICKY = ["²", "١", "\x00", "\x0b", "\x1c", "\x85", "\u2028", "\r", "\n", "\t", " ", "#", ":",
           "(", ")", "-", ".", "e", "nan", "inf", "1e999", "1_0", "0x1", "_", "root", "end",
           "begin", "TX", "rx", "XYZ"]  # fmt: skip

_mutation = st.one_of(
    st.tuples(st.just("delete"), st.floats(0, 1), st.integers(1, 20)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.sampled_from(_TRICKY) | st.text(max_size=4)),
    st.tuples(st.just("replace"), st.floats(0, 1), st.sampled_from(_TRICKY) | st.characters()),
    st.tuples(st.just("truncate"), st.floats(0, 1), st.none()),
    st.tuples(st.just("dup_line"), st.floats(0, 1), st.none()),
    st.tuples(st.just("swap_lines"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(st.just("replace_line"), st.floats(0, 1), st.sampled_from(_TRICKY)),
    st.tuples(st.just("bytes"), st.floats(0, 1), st.binary(min_size=1, max_size=8)),
)


def mutate(text: str, ops) -> str:
    for op, where, arg in ops:
        i = int(where * len(text))
        if op == "delete":
            text = text[:i] + text[i + arg :]
        elif op == "insert":
            text = text[:i] + arg + text[i:]
        elif op == "replace":
            text = text[:i] + arg + text[i + 1 :]
        elif op == "truncate":
            text = text[:i]
        elif op in ("dup_line", "swap_lines", "replace_line"):
            lines = text.split("\n")
            a = min(int(where * len(lines)), len(lines) - 1)
            if op == "dup_line":
                lines.insert(a, lines[a])
            elif op == "replace_line":
                lines[a] = arg
            else:
                b = min(int(arg * len(lines)), len(lines) - 1)
                lines[a], lines[b] = lines[b], lines[a]
            text = "\n".join(lines)
        else:  # random bytes, decoded as the file reader does (latin-1 never fails)
            text = text[:i] + arg.decode("latin-1") + text[i:]
    return text


@pytest.fixture(scope="module")
def small_amc(ch):
    return synth.character_amc(ch, synth.random_poses(ch, np.random.default_rng(9), 3), digits=6)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    asf_ops=st.lists(_mutation, max_size=3),
    amc_ops=st.lists(_mutation, max_size=3),
)
def test_fuzzed_asf_and_amc_raise_only_mocap_format_errors(
    ch, asf_text, small_amc, asf_ops, amc_ops
):
    asf_src, amc_src = mutate(asf_text, asf_ops), mutate(small_amc, amc_ops)
    try:
        skel = parse_asf(asf_src, "fuzz.asf")
        amc = parse_amc(amc_src, "fuzz.amc")
        X = amc_to_poses(skel, bind_amc(amc, skel), ch)
    except MocapFormatError as exc:
        assert exc.source in ("fuzz.asf", "fuzz.amc")
        text = asf_src if exc.source == "fuzz.asf" else amc_src
        n_lines = len(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"))
        assert exc.line is None or 1 <= exc.line <= n_lines
        return
    assert X.shape == (amc.n_frames, ch.n_pose) and np.all(np.isfinite(X))


def test_a_subject_with_other_dof_frames_converts_to_the_same_pose(ch, asf_text, asf):
    """The AMC's rotations are about the subject's own bone axes: an ASF whose lfemur
    axis frame differs (and whose AMC values say the same rotation in it) must give the
    same character pose, not the values read in the character's frame."""
    import warnings

    from scipy.spatial.transform import Rotation

    X = synth.random_poses(ch, np.random.default_rng(3), 6)
    vals = synth.amc_values(ch, X)
    jt = ch.joints[ch.joint_index("lfemur")]
    C = jt.frame
    C2 = C @ Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_matrix()
    # the same local rotation A = C R C^T written in the new frame: R2 = C2^T A C2
    names = [d for d in asf.bones["lfemur"].dofs]
    R = Rotation.from_euler("ZYX", np.deg2rad(vals["lfemur"][:, ::-1])).as_matrix()
    R2 = C2.T @ (C @ R @ C.T) @ C2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        e = Rotation.from_matrix(R2).as_euler("ZYX", degrees=True)[:, ::-1]
    assert names == ["rx", "ry", "rz"]
    vals["lfemur"] = e
    old = " ".join(synth._num(v) for v in synth.frame_axis_degrees(C)) + "  XYZ"
    new = " ".join(synth._num(v) for v in synth.frame_axis_degrees(C2)) + "  XYZ"
    lines = asf_text.split("\n")
    start = next(i for i, ln in enumerate(lines) if ln.strip() == "name lfemur")
    k = next(i for i in range(start, len(lines)) if lines[i].strip().startswith("axis"))
    assert lines[k].strip() == f"axis {old}"
    lines[k] = lines[k].replace(old, new)
    asf2 = parse_asf("\n".join(lines), "other.asf")
    got = amc_to_poses(asf2, bind_amc(parse_amc(synth.format_amc(vals), "o.amc"), asf2), ch)
    np.testing.assert_allclose(forward_batch(ch, got), forward_batch(ch, X), atol=1e-9)


def test_single_line_units_and_byte_order_marks(ch, asf_text, asf):
    import re

    one = re.sub(r":units\n(  .*\n)+", ":units length 0.45 angle deg\n", asf_text, count=1)
    assert one != asf_text
    a1 = parse_asf(one, "one.asf")
    assert a1.length_unit == 0.45 and a1.angle_degrees and a1.metres_per_unit == asf.metres_per_unit
    with pytest.raises(MocapFormatError, match="name value pairs"):
        parse_asf(asf_text.replace(":units\n", ":units length\n"), "bad.asf")
    a2 = parse_asf("\ufeff" + asf_text, "bom.asf")
    assert a2.name == asf.name and a2.bones.keys() == asf.bones.keys()
    X = synth.random_poses(ch, np.random.default_rng(4), 3)
    amc = synth.character_amc(ch, X)
    np.testing.assert_array_equal(read_poses(asf, "\ufeff" + amc, ch), read_poses(asf, amc, ch))
