"""BVH export with a standard T-pose rest (core.retarget.export, rest="tpose").

The same world poses as the character's own rest (joint positions within 0.01 mm,
read back by our reader and by bvhio), a zero pose retargeting tools expect (legs
straight down, arms level, the feet on the floor and the root at hip height), bone
lengths of any character (a scaled one included), and what a tool that copies
rotations onto a T-pose rig gets from each rest.
"""

from __future__ import annotations

import inspect
import json
from dataclasses import replace

import numpy as np
import pytest
import synth

from core.body.kinematics import forward, forward_batch, local_rotations_batch
from core.body.skeleton import Character
from core.cli.main import main
from core.mocap.bvh import bvh_local_transforms, bvh_world_transforms, read_bvh
from core.retarget.export import write_character_bvh
from core.retarget.retarget import bvh_to_poses, standard_tpose, zero_pose_geometry
from core.retarget.schemes import map_skeleton


@pytest.fixture(scope="module")
def X(ch):
    return synth.random_poses(ch, np.random.default_rng(31), 40)


def file_positions(ch, path, scale: float) -> np.ndarray:
    """Joint positions (F, J, 3) in metres, in the character's joint order, as read."""
    m = read_bvh(path)
    P, _ = bvh_world_transforms(m)
    order = [m.skeleton.index(jt.bvh_name) for jt in ch.joints]
    return P[:, order] / scale


@pytest.mark.parametrize("unit,scale", [("cm", 100.0), ("m", 1.0)])
def test_tpose_rest_keeps_every_joint_where_it_was(ch, X, tmp_path, unit, scale):
    path = write_character_bvh(tmp_path / "t.bvh", ch, X, unit=unit, rest="tpose")
    err = np.abs(file_positions(ch, path, scale) - forward_batch(ch, X)).max()
    assert err < 1e-5  # 0.01 mm (measured: 3e-8 m, the file's 8 decimals)
    Y, first = bvh_to_poses(read_bvh(path), ch)  # and read back onto the character
    assert first == 0 and np.abs(forward_batch(ch, Y) - forward_batch(ch, X)).max() < 1e-5


def test_bvhio_sees_the_same_joints(ch, X, tmp_path):
    bvhio = pytest.importorskip("bvhio")
    path = write_character_bvh(tmp_path / "b.bvh", ch, X[:10], rest="tpose")
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    names = [j.Name for j, _, _ in layout]
    order = [next(i for i, jt in enumerate(ch.joints) if jt.bvh_name == n) for n in names]
    ours = forward_batch(ch, X[:10])[:, order]
    worst = 0.0
    for f in range(10):
        root.loadPose(f)
        theirs = np.array([list(j.PositionWorld) for j, _, _ in layout], dtype=float) / 100
        worst = max(worst, float(np.abs(theirs - ours[f]).max()))
    print(f"bvhio vs posetrace FK: {worst * 1000:.5f} mm")
    assert worst < 1e-5  # 0.01 mm; bvhio computes in float32
    # bvhio's rest pose is the T-pose: legs straight down
    root.loadRestPose()
    P = {j.Name: np.array(list(j.PositionWorld)) for j, _, _ in layout}
    leg = P["LeftFoot"] - P["LeftUpLeg"]
    assert np.degrees(np.arccos(-leg[1] / np.linalg.norm(leg))) < 0.01


def test_tpose_zero_pose_is_what_retargeting_tools_expect(ch, X, tmp_path):
    t = read_bvh(write_character_bvh(tmp_path / "t.bvh", ch, X[:2], rest="tpose"))
    c = read_bvh(write_character_bvh(tmp_path / "c.bvh", ch, X[:2], rest="cmu"))
    gt = zero_pose_geometry(t, map_skeleton(t.skeleton.names, "t"))
    gc = zero_pose_geometry(c, map_skeleton(c.skeleton.names, "c"))
    print("tpose", gt, "\ncmu", gc)
    assert (
        max(gt["legs_from_vertical_deg"]) < 0.01
        and max(map(abs, gt["arms_below_level_deg"])) < 0.01
    )
    assert abs(gt["lowest_point"]) < 1e-6  # the feet on the floor
    hip = 100 * standard_tpose(ch)[1]
    assert gt["root_height"] == pytest.approx(hip, abs=1e-4) and 90 < hip < 100
    # the character's own rest: legs splayed 20 degrees, feet 91 cm below the floor
    assert min(gc["legs_from_vertical_deg"]) > 19 and gc["lowest_point"] < -85
    assert gc["root_height"] == 0.0
    # the first frame is the same in both
    np.testing.assert_allclose(
        bvh_world_transforms(t)[0][:, [t.skeleton.index(n) for n in c.skeleton.names]],
        bvh_world_transforms(c)[0],
        atol=1e-6,
    )


def test_a_tpose_retargeter_gets_the_pose_only_from_a_tpose_rest(ch, tmp_path):
    """What a tool does that assumes both rigs stand in a T-pose and copies each joint's
    rotation channels onto its own T-pose rig (same names, its own bone lengths): from a
    T-pose export it gets the poses exactly, from the CMU rest the legs come out turned
    by the difference of the rests (about 20 degrees at the hips)."""
    rng = np.random.default_rng(32)
    X = synth.random_poses(ch, rng, 50, spread=0.4)
    rig = forward(ch, standard_tpose(ch))  # the tool's rig: the standard T-pose
    out = {}
    for rest in ("cmu", "tpose"):
        m = read_bvh(write_character_bvh(tmp_path / f"{rest}.bvh", ch, X, rest=rest))
        _, L = bvh_local_transforms(m)
        order = [m.skeleton.index(jt.bvh_name) for jt in ch.joints]
        L = L[:, order]
        # the rig's offsets: its T-pose bones, in the rig's (world-aligned) zero pose
        off = np.array([rig.positions[j] - rig.positions[jt.parent] if jt.parent >= 0 else
                        np.zeros(3) for j, jt in enumerate(ch.joints)])  # fmt: skip
        P = np.zeros((len(X), ch.n_joints, 3))
        Wr = np.zeros_like(L)
        for j, jt in enumerate(ch.joints):
            if jt.parent < 0:
                Wr[:, j], P[:, j] = L[:, j], X[:, :3]
            else:
                Wr[:, j] = Wr[:, jt.parent] @ L[:, j]
                P[:, j] = P[:, jt.parent] + Wr[:, jt.parent] @ off[j]
        d = np.linalg.norm(P - forward_batch(ch, X), axis=2)
        out[rest] = (100 * d.mean(), 100 * d.max())
    print("copy onto a T-pose rig, mean/max cm:", out)
    assert out["tpose"][1] < 1e-3  # exact
    assert out["cmu"][0] > 3.0 and out["cmu"][1] > 20.0  # measured 4.7 cm mean, 30 cm max


def scaled(ch: Character, legs: float, arms: float) -> Character:
    """The character with longer/shorter legs and arms (offsets and bones scaled):
    the geometry proportions change, every joint, coordinate and limit stays."""
    legs_j = {"lfemur", "ltibia", "lfoot", "ltoes", "rfemur", "rtibia", "rfoot", "rtoes"}
    arm_j = {"lhumerus", "lradius", "lwrist", "lhand", "lfingers", "lthumb",
             "rhumerus", "rradius", "rwrist", "rhand", "rfingers", "rthumb"}  # fmt: skip
    joints = []
    for jt in ch.joints:
        k_off = legs if jt.name in legs_j else arms if jt.name in arm_j else 1.0
        k_bone = legs if jt.name in legs_j else arms if jt.name in arm_j else 1.0
        joints.append(replace(jt, offset=jt.offset * k_off, bone=jt.bone * k_bone))
    return Character(joints, ch.lower, ch.upper, dict(ch.provenance))


def test_tpose_rest_composes_with_other_bone_lengths(ch, tmp_path):
    """A figurine's bones (proportions helper): the rest's rotations do not depend on
    lengths, so the T-pose rest of a scaled character is exact too."""
    small = scaled(ch, legs=0.6, arms=1.3)
    X = synth.random_poses(small, np.random.default_rng(33), 20)
    path = write_character_bvh(tmp_path / "s.bvh", small, X, rest="tpose")
    assert np.abs(file_positions(small, path, 100.0) - forward_batch(small, X)).max() < 1e-5
    m = read_bvh(path)
    g = zero_pose_geometry(m, map_skeleton(m.skeleton.names, "s"))
    assert max(g["legs_from_vertical_deg"]) < 0.01 and abs(g["lowest_point"]) < 1e-6
    assert g["root_height"] == pytest.approx(100 * standard_tpose(small)[1], abs=1e-4)
    assert g["root_height"] < 0.8 * 100 * standard_tpose(ch)[1]  # short legs: a low root


def test_rest_option_is_checked(ch, X, tmp_path):
    with pytest.raises(ValueError, match="rest must be one of cmu, tpose"):
        write_character_bvh(tmp_path / "x.bvh", ch, X, rest="apose")


def test_commands_write_the_rest_asked_for(ch, tmp_path, capsys):
    src = write_character_bvh(
        tmp_path / "src.bvh", ch, synth.random_poses(ch, np.random.default_rng(3), 5)
    )
    for rest in ("tpose", "cmu"):
        out = tmp_path / f"conv_{rest}.bvh"
        assert main(["convert", str(src), "-o", str(out), "--rest", rest]) == 0
        m = read_bvh(out)
        g = zero_pose_geometry(m, map_skeleton(m.skeleton.names, str(out)))
        assert (max(g["legs_from_vertical_deg"]) < 0.01) == (rest == "tpose")
    assert main(["convert", str(src), "-o", str(tmp_path / "d.bvh")]) == 0  # default: cmu
    assert read_bvh(tmp_path / "d.bvh").skeleton.offsets[0].tolist() == [0.0, 0.0, 0.0]
    capsys.readouterr()
    assert main(["data", "inspect", str(tmp_path / "conv_tpose.bvh"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["scheme"] == "posetrace" and info["zero_pose"]["lowest_point"] == 0.0


def test_the_window_exports_a_tpose_rest(ch, tmp_path):
    """Posing.export_bvh (File > Export BVH) and Session.export_bvhs (Export all posed
    photos) write the T-pose rest unless told otherwise."""
    from core.annotate.posing import Posing
    from core.annotate.session import Session
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    prior = load_prior(resource_path(DEFAULT_PRIOR))
    p = Posing.for_image(ch, prior, 640, 480)
    p.export_bvh(tmp_path / "one.bvh")
    m = read_bvh(tmp_path / "one.bvh")
    assert m.skeleton.offsets[0][1] == pytest.approx(100 * standard_tpose(ch)[1], abs=1e-4)
    p.export_bvh(tmp_path / "cmu.bvh", rest="cmu")
    assert read_bvh(tmp_path / "cmu.bvh").skeleton.offsets[0].tolist() == [0.0, 0.0, 0.0]
    assert inspect.signature(Session.export_bvhs).parameters["rest"].default == "tpose"
    np.testing.assert_allclose(
        local_rotations_batch(ch, bvh_to_poses(m, ch)[0]),
        local_rotations_batch(ch, p.x[None]),
        atol=1e-6,
    )
