"""Foreign BVH skeletons retargeted onto the character (core.retarget.retarget, .schemes).

Round trips: character poses -> a foreign skeleton's BVH -> read back. Each naming
scheme gets a skeleton written here, with the scheme's joint names (literal, not from
the table under test), its own proportions, rest pose (T-pose, A-pose, a first frame,
a zero pose lying on its side), channel order, unit, up axis, and the extra joints
such skeletons have (twist segments and leaves, fingers, end joints). Where a
skeleton has fewer spine or neck joints than the character, the poses are ones it can
hold (those character joints share the turn evenly, as the retargeter spreads it).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import synth
from scipy.spatial.transform import Rotation

from core.body.kinematics import forward, forward_batch, forward_batch_with_rotations
from core.errors import MocapFormatError
from core.mocap.bvh import parse_bvh
from core.retarget.figures import FIGURES, figure_bvh, humanoid
from core.retarget.retarget import bvh_to_poses, project_joint, slerp_world, standard_tpose
from core.retarget.schemes import load_joint_map, match_skeleton


def upright_poses(ch, rng, n: int, spread: float = 0.5) -> np.ndarray:
    """Joint coordinates anywhere in the limit boxes (shrunk by ``spread``), standing
    roughly upright (any heading, tilted up to ~10 degrees), as motion capture is."""
    X = synth.random_poses(ch, rng, n, spread=spread)
    yaw = Rotation.from_euler("y", rng.uniform(-180, 180, (n, 1)), degrees=True)
    X[:, 3:6] = (yaw * Rotation.from_rotvec(rng.normal(0, 0.08, (n, 3)))).as_rotvec()
    X[:, :3] = np.array([0.0, 1.0, 0.0]) + rng.normal(0, [0.6, 0.05, 0.6], (n, 3))
    return X


def upright_motion(ch, rng, n: int, spread: float = 0.5) -> np.ndarray:
    """n poses of smooth motion through upright key poses (every 20th is one): motion
    goes on from frame 0 as captured motion does, so a rest frame put before it stands
    apart (random poses jump every frame)."""
    keys = upright_poses(ch, rng, (n - 1) // 20 + 2, spread=spread)
    return synth.smooth_motion(keys, 20)[:n]


def share_chain(ch, X: np.ndarray, joints: tuple[str, ...]) -> np.ndarray:
    """Poses whose ``joints`` (consecutive in a chain) turn evenly, in the world, from
    the first one's parent towards the last one (which keeps its world rotation): what
    a skeleton with one bone for all of them holds."""
    WT = forward(ch, standard_tpose(ch)).rotations
    _, W = forward_batch_with_rotations(ch, X)
    idx = [ch.joint_index(n) for n in joints]
    p = ch.joints[idx[0]].parent
    Dp, Dt = W[:, p] @ WT[p].T, W[:, idx[-1]] @ WT[idx[-1]].T
    Wn = W.copy()
    for q, j in enumerate(idx[:-1], start=1):
        Wn[:, j] = slerp_world(Dp, Dt, q / len(idx)) @ WT[j]
    X = X.copy()
    for j in idx:
        A = np.einsum("fji,fjk->fik", Wn[:, ch.joints[j].parent], Wn[:, j])
        sl = ch.coords_of(ch.joints[j].name)
        X[:, 6 + sl.start : 6 + sl.stop] = project_joint(ch, j, A)
    return X


def max_error(ch, X, Y) -> float:
    assert X.shape == Y.shape
    return float(np.linalg.norm(forward_batch(ch, X) - forward_batch(ch, Y), axis=2).max())


# --------------------------------------------------------------------------- the skeletons

ARM_LEG_MB = {"shoulder": "{Side}Shoulder", "upperarm": "{Side}Arm", "forearm": "{Side}ForeArm",
              "hand": "{Side}Hand", "thigh": "{Side}UpLeg", "shin": "{Side}Leg",
              "foot": "{Side}Foot", "toe": "{Side}ToeBase"}  # fmt: skip


def mixamo():
    return humanoid(
        "test-mixamo",
        hips="mixamorig:Hips",
        spine=[("mixamorig:Spine", ("lowerback", 0.0), "lowerback"),
               ("mixamorig:Spine1", ("upperback", 0.0), "upperback"),
               ("mixamorig:Spine2", ("thorax", 0.0), "thorax")],
        neck=[("mixamorig:Neck", ("lowerneck", 0.0), "upperneck")],
        head="mixamorig:Head", head_end="mixamorig:HeadTop_End",
        limbs={k: "mixamorig:" + v for k, v in ARM_LEG_MB.items()}
        | {"index": "mixamorig:{Side}HandIndex1", "thumb": "mixamorig:{Side}HandThumb1",
           "toe_end": "mixamorig:{Side}Toe_End"},
        rest="apose", arm_drop=40.0, order="ZXY", unit=100.0, legs=1.07, upper=0.93,
    )  # fmt: skip


def motionbuilder():
    return humanoid(
        "test-humanik",
        hips="Hips",
        spine=[("Spine", ("lowerback", 0.0), "lowerback"),
               ("Spine1", ("lowerback", 0.5), "lowerback"),
               ("Spine2", ("upperback", 0.0), "upperback"),
               ("Spine3", ("thorax", 0.0), "thorax")],
        neck=[("Neck", ("lowerneck", 0.0), "lowerneck"), ("Neck1", ("upperneck", 0.0), "upperneck")],
        head="Head",
        limbs=ARM_LEG_MB | {"upperarm_twist": "{Side}ArmRoll", "forearm_twist": "{Side}ForeArmRoll",
                            "thigh_twist": "{Side}UpLegRoll", "calf_twist": "{Side}LegRoll",
                            "index": "{Side}HandIndex1", "middle": "{Side}HandMiddle1"},
        rest="tpose", order="XZY", unit=1.0, legs=0.9, upper=1.12,
    )  # fmt: skip


def biovision():
    return humanoid(
        "test-biovision",
        hips="Hips",
        spine=[("Chest", ("lowerback", 0.0), "thorax")],
        neck=[("Neck", ("lowerneck", 0.0), "upperneck")],
        head="Head",
        limbs={"shoulder": "{Side}Collar", "upperarm": "{Side}UpArm", "forearm": "{Side}LowArm",
               "hand": "{Side}Hand", "index": "{Side}Finger1", "thumb": "{Side}Thumb",
               "thigh": "{Side}UpLeg", "shin": "{Side}LowLeg", "foot": "{Side}Foot"},
        rest="tpose", order="YXZ", unit=1 / 0.0254, legs=1.02, upper=1.1,
    )  # fmt: skip


def biped():
    return humanoid(
        "test-biped",
        hips="Bip01_Pelvis", root="Bip01", hips_positions=True,
        spine=[("Bip01_Spine", ("lowerback", 0.0), "lowerback"),
               ("Bip01_Spine1", ("upperback", 0.0), "upperback"),
               ("Bip01_Spine2", ("thorax", 0.0), "thorax")],
        neck=[("Bip01_Neck", ("lowerneck", 0.0), "upperneck")],
        head="Bip01_Head", head_end="Bip01_HeadNub",
        limbs={"shoulder": "Bip01_{S}_Clavicle", "upperarm": "Bip01_{S}_UpperArm",
               "forearm": "Bip01_{S}_Forearm", "hand": "Bip01_{S}_Hand",
               "index": "Bip01_{S}_Finger1", "thumb": "Bip01_{S}_Finger0",
               "thigh": "Bip01_{S}_Thigh", "shin": "Bip01_{S}_Calf", "foot": "Bip01_{S}_Foot",
               "toe": "Bip01_{S}_Toe0", "toe_end": "Bip01_{S}_Toe0Nub"},
        rest="tpose", order="ZYX", unit=100.0, up="z", legs=0.95, upper=0.95,
    )  # fmt: skip


def rigify():
    return humanoid(
        "test-rigify",
        hips="DEF-spine",
        spine=[("DEF-spine.001", ("lowerback", 0.0), "lowerback"),
               ("DEF-spine.002", ("upperback", 0.0), "upperback"),
               ("DEF-spine.003", ("thorax", 0.0), "thorax")],
        neck=[("DEF-spine.004", ("lowerneck", 0.0), "lowerneck"),
              ("DEF-spine.005", ("upperneck", 0.0), "upperneck")],
        head="DEF-spine.006",
        limbs={"shoulder": "DEF-shoulder.{S}", "upperarm": "DEF-upper_arm.{S}",
               "upperarm_seg": "DEF-upper_arm.{S}.001", "forearm": "DEF-forearm.{S}",
               "forearm_seg": "DEF-forearm.{S}.001", "hand": "DEF-hand.{S}",
               "index": "DEF-f_index.01.{S}", "thumb": "DEF-thumb.01.{S}",
               "pelvis": "DEF-pelvis.{S}", "thigh": "DEF-thigh.{S}",
               "thigh_seg": "DEF-thigh.{S}.001", "shin": "DEF-shin.{S}",
               "shin_seg": "DEF-shin.{S}.001", "foot": "DEF-foot.{S}", "toe": "DEF-toe.{S}"},
        rest="tpose", rest_in="frame", rest_turn=80.0, order="YZX", unit=1.0, legs=1.0,
        upper=1.05, twist=50.0,
    )  # fmt: skip


def unreal():
    return humanoid(
        "test-unreal",
        hips="pelvis", root="root", hips_positions=True,
        spine=[("spine_01", ("lowerback", 0.0), "lowerback"),
               ("spine_02", ("lowerback", 0.6), "lowerback"),
               ("spine_03", ("upperback", 0.0), "upperback"),
               ("spine_04", ("thorax", 0.0), "thorax"),
               ("spine_05", ("thorax", 0.5), "thorax")],
        neck=[("neck_01", ("lowerneck", 0.0), "lowerneck"),
              ("neck_02", ("upperneck", 0.0), "upperneck")],
        head="head",
        limbs={"shoulder": "clavicle_{s}", "upperarm": "upperarm_{s}",
               "upperarm_twist": "upperarm_twist_01_{s}", "forearm": "lowerarm_{s}",
               "forearm_twist": "lowerarm_twist_01_{s}", "hand": "hand_{s}",
               "index": "index_01_{s}", "middle": "middle_01_{s}", "thumb": "thumb_01_{s}",
               "thigh": "thigh_{s}", "thigh_twist": "thigh_twist_01_{s}", "shin": "calf_{s}",
               "calf_twist": "calf_twist_01_{s}", "foot": "foot_{s}", "toe": "ball_{s}"},
        rest="apose", arm_drop=50.0, order="XYZ", unit=100.0, up="z", legs=1.1, upper=1.0,
    )  # fmt: skip


def unity(lying: bool = False):
    """A research set's skeleton: joint_Root + Hips/Spine/Chest/Neck/Head, 30 fps."""
    return humanoid(
        "test-unity" + ("-lying" if lying else ""),
        hips="Hips", root="joint_Root", hips_positions=True,
        spine=[("Spine", ("lowerback", 0.0), "upperback"), ("Chest", ("thorax", 0.0), "thorax")],
        neck=[("Neck", ("lowerneck", 0.0), "upperneck")],
        head="Head",
        limbs={"shoulder": "Shoulder_{S}", "upperarm": "UpperArm_{S}", "forearm": "LowerArm_{S}",
               "hand": "Hand_{S}", "thigh": "UpperLeg_{S}", "shin": "LowerLeg_{S}",
               "foot": "Foot_{S}", "toe": "Toes_{S}"},
        rest="tpose", order="ZXY", unit=100.0, legs=0.97, upper=1.03, lying=lying,
    )  # fmt: skip


def plain():
    return humanoid(
        "test-plain",
        hips="Hips",
        spine=[("Spine", ("lowerback", 0.0), "lowerback"), ("Spine1", ("upperback", 0.0), "upperback"),
               ("Chest", ("thorax", 0.0), "thorax")],
        neck=[("Neck", ("lowerneck", 0.0), "upperneck")],
        head="Head",
        limbs={"shoulder": "{Side}Collar", "upperarm": "{Side}Shoulder", "forearm": "{Side}Elbow",
               "hand": "{Side}Wrist", "index": "{Side}Finger1", "thigh": "{Side}Hip",
               "shin": "{Side}Knee", "foot": "{Side}Ankle", "toe": "{Side}Toe"},
        rest="apose", arm_drop=30.0, order="ZYX", unit=1.0, legs=1.0, upper=1.0,
    )  # fmt: skip


#: scheme -> (skeleton, the character chains it has one bone for, expected rest)
SKELETONS = {
    "mixamo": (mixamo, [("lowerneck", "upperneck")], "zero pose (A-pose)"),
    "motionbuilder": (motionbuilder, [], "zero pose (T-pose)"),
    "biovision": (biovision, [("lowerback", "upperback", "thorax"), ("lowerneck", "upperneck")],
                  "zero pose (T-pose)"),
    "biped": (biped, [("lowerneck", "upperneck")], "zero pose (T-pose)"),
    "rigify": (rigify, [], "frame 0 (T-pose)"),
    "unreal": (unreal, [], "zero pose (A-pose)"),
    "unity": (unity, [("lowerback", "upperback"), ("lowerneck", "upperneck")], "zero pose (T-pose)"),
    "plain": (plain, [("lowerneck", "upperneck")], "zero pose (A-pose)"),
}  # fmt: skip


@pytest.mark.parametrize("scheme", list(SKELETONS))
def test_round_trip_through_each_naming_scheme(ch, scheme):
    """character -> that scheme's skeleton -> character: every joint within 1 cm (it is
    exact to the file's digits), the scheme recognised, nothing unmapped."""
    make, shared, rest = SKELETONS[scheme]
    fig = make()
    rng = np.random.default_rng(sum(map(ord, scheme)))
    X = upright_motion(ch, rng, 60)
    for chain in shared:
        X = share_chain(ch, X, chain)
    text = figure_bvh(ch, X, fig, fps=30.0, seed=1)
    motion = parse_bvh(text, f"{scheme}.bvh")
    info: dict = {}
    Y, first = bvh_to_poses(motion, ch, info=info)
    err = max_error(ch, X, Y)
    print(scheme, f"max joint error {err * 1000:.4f} mm", info["rest"], info["up"], info["unit"])
    assert err < 0.01
    assert err < 1e-4  # what it measures: exact but for the file's 10 digits
    assert info["scheme"] == scheme and info["unmapped"] == []
    assert rest in info["rest"]
    assert first == (1 if fig.rest_in == "frame" else 0) and len(Y) == len(X)
    assert info["up"] == fig.up
    assert info["unit"] == {100.0: "cm", 1.0: "m", 1 / 0.0254: "inch"}[fig.unit]
    # twist bones, fingers and end joints are known, not used
    assert info["ignored"] and not set(info["ignored"]) & {
        n for v in info["roles"].values() for n in v
    }


def test_a_chain_with_fewer_bones_spreads_the_turn_evenly(ch):
    """On arbitrary poses a one-neck skeleton cannot be exact: the neck comes back
    turned evenly, the rest of the body exactly (to within 1 cm everywhere else)."""
    fig = mixamo()
    X = upright_poses(ch, np.random.default_rng(5), 40)
    Y, _ = bvh_to_poses(parse_bvh(figure_bvh(ch, X, fig), "m.bvh"), ch)
    d = np.linalg.norm(forward_batch(ch, X) - forward_batch(ch, Y), axis=2)
    below_neck = [j for j, jt in enumerate(ch.joints)
                  if jt.name not in ("upperneck", "head")]  # fmt: skip
    assert d[:, below_neck].max() < 1e-4
    assert d.max() > 0.005  # the head does move: the skeleton lacks a joint
    Z, _ = bvh_to_poses(parse_bvh(figure_bvh(ch, Y, fig), "m2.bvh"), ch)
    assert max_error(ch, Y, Z) < 1e-4  # what it brings back, it keeps


def test_zero_pose_lying_on_its_side(ch):
    """Some exporters leave the skeleton's zero pose lying (bones along +X) and stand it
    up with the hips' channels in every frame: the rest is still found and matched."""
    fig = unity(lying=True)
    X = share_chain(ch, share_chain(ch, upright_poses(ch, np.random.default_rng(8), 30),
                                    ("lowerback", "upperback")), ("lowerneck", "upperneck"))  # fmt: skip
    text = figure_bvh(ch, X, fig)
    motion = parse_bvh(text, "lying.bvh")
    from core.mocap.bvh import bvh_world_transforms

    hips = motion.skeleton.index("Hips")
    off = motion.skeleton.offsets[motion.skeleton.index("Chest")]
    assert abs(off[0]) > 5 * abs(off[1])  # the spine points along X at rest
    turn = Rotation.from_matrix(bvh_world_transforms(motion)[1][:, hips]).magnitude()
    assert np.degrees(turn).min() > 60  # the channels stand it up in every frame
    info: dict = {}
    Y, _ = bvh_to_poses(motion, ch, info=info)
    assert max_error(ch, X, Y) < 1e-4
    assert "zero pose (T-pose)" in info["rest"]


def _move_first_frame(text: str, to: int) -> str:
    head, motion = text.split("MOTION\n")
    lines = motion.splitlines()
    rows = lines[2:]
    rows.insert(to, rows.pop(0))
    return head + "MOTION\n" + "\n".join(lines[:2] + rows) + "\n"


def test_a_rest_in_mid_motion_is_used_only_when_given(ch):
    """A T-pose in the middle of the motion is not searched for (issue 27: 94 clips of a
    studio set were calibrated on a mid-motion frame that looked like one): the rest is
    derived from the offsets and the motion, and the frame stays motion; given with
    --rest-frame it is checked and calibrated on."""
    fig = rigify()
    X = upright_poses(ch, np.random.default_rng(9), 20)
    text = _move_first_frame(figure_bvh(ch, X, fig), 7)  # the T-pose is frame 7 now
    motion = parse_bvh(text, "rest7.bvh")
    info: dict = {}
    Y, first = bvh_to_poses(motion, ch, info=info)
    assert info["rest"].startswith("derived from the offsets and the motion (no T- or A-pose")
    assert info["calibration"]["method"] == "derived" and info["warnings"] == []
    assert first == 0 and len(Y) == 21
    keep = [i for i in range(21) if i != 7]
    assert max_error(ch, X, Y[keep]) < 2e-3
    Y2, _ = bvh_to_poses(motion, ch, rest_frame=7, info=(given := {}))
    assert given["rest"] == "frame 7 (T-pose), as given" and given["calibration"]["check"]["passed"]
    assert max_error(ch, X, Y2[keep]) < 1e-4
    with pytest.raises(MocapFormatError, match="frames 0..20") as ei:
        bvh_to_poses(motion, ch, rest_frame=21)
    assert ei.value.source == "rest7.bvh"


def test_no_rest_pose_anywhere_is_derived_and_a_bent_frame_given_is_not_used(ch):
    fig = rigify()
    X = upright_poses(ch, np.random.default_rng(10), 10, spread=0.8)
    text = figure_bvh(ch, X, fig)
    head, motion = text.split("MOTION\n")
    rows = motion.splitlines()
    cut = head + "MOTION\n" + f"Frames: {len(rows) - 3}\n" + "\n".join([rows[1], *rows[3:]]) + "\n"
    info: dict = {}
    Y, first = bvh_to_poses(parse_bvh(cut, "norest.bvh"), ch, info=info)
    assert info["rest"].startswith("derived from the offsets and the motion (no T- or A-pose")
    assert "zero pose has" in info["rest"] and "frame 0 has" in info["rest"]
    assert first == 0 and max_error(ch, X, Y) < 5e-3  # 10 poses anywhere in 80% of the limits
    # a frame given that is no T- or A-pose: a warning, the rest derived, frame 0 kept
    Y3, first3 = bvh_to_poses(parse_bvh(cut, "norest.bvh"), ch, rest_frame=0, info=(i3 := {}))
    assert first3 == 0 and len(Y3) == len(Y) and max_error(ch, Y, Y3) < 1e-9
    assert len(i3["warnings"]) == 1
    assert re.match(r"--rest-frame 0: frame 0 is no T- or A-pose \(.*degrees.*\): calibrated "
                    r"from the offsets and the motion instead", i3["warnings"][0])  # fmt: skip


def test_channel_orders_and_units_do_not_matter(ch):
    X = upright_poses(ch, np.random.default_rng(11), 15)
    X = share_chain(ch, X, ("lowerneck", "upperneck"))
    base = mixamo()
    from dataclasses import replace

    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        for unit in (1.0, 100.0, 1000.0, 1 / 0.0254):
            fig = replace(base, order=order, unit=unit)
            Y, _ = bvh_to_poses(parse_bvh(figure_bvh(ch, X, fig), "o.bvh"), ch)
            assert max_error(ch, X, Y) < 1e-4, (order, unit)


# --------------------------------------------------------------------------- refusals and reports


def test_missing_parts_are_named(ch):
    text = figure_bvh(ch, upright_poses(ch, np.random.default_rng(1), 2), mixamo())
    broken = text.replace("mixamorig:LeftForeArm", "mixamorig:LeftElbowThing")
    with pytest.raises(MocapFormatError) as ei:
        bvh_to_poses(parse_bvh(broken, "broken.bvh"), ch)
    msg = str(ei.value)
    assert msg.startswith("broken.bvh: too few joints map onto the character (mixamo naming")
    assert "missing left_forearm (LeftForeArm)" in msg
    assert "mixamorig:LeftElbowThing" in msg and "--map" in msg


def test_unmapped_joints_are_reported_not_guessed(ch):
    X = share_chain(ch, upright_poses(ch, np.random.default_rng(2), 5), ("lowerneck", "upperneck"))
    text = figure_bvh(ch, X, mixamo())
    # a prop under the right hand: a joint no table knows
    text = text.replace(
        "JOINT mixamorig:RightHandIndex1",
        "JOINT Sword\n{\nOFFSET 0 -10 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 -80 0\n}\n}\nJOINT mixamorig:RightHandIndex1",
        1,
    )
    lines = text.split("\n")
    k = lines.index("MOTION")
    # the Sword's 3 channels go where the hierarchy puts them in each row
    sk = parse_bvh(text.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.1\n", "x").skeleton
    col = int(sk.channel_starts[sk.index("Sword")])
    rows = []
    for r in lines[k + 3 :]:
        if r:
            v = r.split()
            rows.append(" ".join(v[:col] + ["5", "-3", "2"] + v[col:]))
    text = "\n".join(lines[: k + 3] + rows) + "\n"
    info: dict = {}
    Y, _ = bvh_to_poses(parse_bvh(text, "prop.bvh"), ch, info=info)
    assert info["unmapped"] == ["Sword"]
    assert max_error(ch, X, Y) < 1e-4


def test_two_joints_for_one_part_is_refused(ch):
    text = figure_bvh(ch, upright_poses(ch, np.random.default_rng(3), 2), unity())
    text = text.replace("JOINT Toes_L", "JOINT LeftFoot")  # Foot_L and LeftFoot: both left_foot
    with pytest.raises(
        MocapFormatError, match=r"two joints for one role.*left_foot \('Foot_L', 'LeftFoot'\)"
    ):
        bvh_to_poses(parse_bvh(text, "two.bvh"), ch)


def test_the_tables_know_the_common_schemes():
    cases = {
        "mixamo": ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Head", "mixamorig:LeftArm"],
        "unreal": ["root", "pelvis", "spine_01", "head", "upperarm_l", "lowerarm_l", "thigh_l", "calf_l"],
        "rigify": ["DEF-spine", "DEF-spine.001", "DEF-spine.006", "DEF-upper_arm.L", "DEF-shin.R"],
        "biped": ["Bip01", "Bip01_Pelvis", "Bip01_Head", "Bip01_L_UpperArm", "Bip01_R_Calf"],
        "biovision": ["Hips", "Chest", "Head", "LeftUpArm", "LeftLowArm", "LeftLowLeg"],
        "unity": ["joint_Root", "Hips", "Spine", "Chest", "Neck", "Head", "UpperArm_L", "LowerLeg_R"],
        "plain": ["Hips", "Spine", "Head", "LeftShoulder", "LeftElbow", "LeftKnee", "RightAnkle"],
    }  # fmt: skip
    for scheme, names in cases.items():
        assert match_skeleton(names)[0].scheme == scheme, names
    # the same names spelled another way: case, a namespace, spaces
    assert match_skeleton(["Armature:HIPS", "Armature:Spine", "Armature:LeftUpLeg"])[0].roles[
        "hips"
    ] == [0]
    sm, _ = match_skeleton(["Bip01", "Bip01 Pelvis", "Bip01 L Thigh"])
    assert sm.scheme == "biped" and sm.joint("left_thigh") == 2


# --------------------------------------------------------------------------- joint mapping files


def custom_skeleton():
    """A skeleton with names no table knows."""
    return humanoid(
        "custom",
        hips="pelvis_jnt",
        spine=[("spine_a", ("lowerback", 0.0), "lowerback"), ("spine_b", ("upperback", 0.0), "upperback"),
               ("spine_c", ("thorax", 0.0), "thorax")],
        neck=[("neck_a", ("lowerneck", 0.0), "lowerneck"), ("neck_b", ("upperneck", 0.0), "upperneck")],
        head="skull",
        limbs={"shoulder": "clav{S}", "upperarm": "arm{S}", "forearm": "elbow{S}", "hand": "wrist{S}",
               "thigh": "leg{S}", "shin": "knee{S}", "foot": "heel{S}", "toe": "ball{S}"},
        order="XYZ", unit=100.0,
    )  # fmt: skip


def custom_map() -> dict:
    joints = {"hips": "pelvis_jnt", "spine": ["spine_a", "spine_b", "spine_c"],
              "neck": ["neck_a", "neck_b"], "head": "skull"}  # fmt: skip
    for side, S in (("left", "L"), ("right", "R")):
        for part, n in (("shoulder", "clav"), ("upperarm", "arm"), ("forearm", "elbow"),
                        ("hand", "wrist"), ("thigh", "leg"), ("shin", "knee"), ("foot", "heel"),
                        ("toe", "ball")):  # fmt: skip
            joints[f"{side}_{part}"] = f"{n}{S}"
    return {"format": "posetrace-joint-map", "version": 1, "scheme": "none", "joints": joints}


def test_a_joint_map_maps_any_names(ch, tmp_path):
    X = upright_poses(ch, np.random.default_rng(12), 20)
    text = figure_bvh(ch, X, custom_skeleton())
    with pytest.raises(MocapFormatError, match="too few joints"):
        bvh_to_poses(parse_bvh(text, "c.bvh"), ch)
    path = tmp_path / "map.json"
    path.write_text(json.dumps(custom_map()))
    info: dict = {}
    Y, _ = bvh_to_poses(parse_bvh(text, "c.bvh"), ch, joint_map=load_joint_map(path), info=info)
    assert max_error(ch, X, Y) < 1e-4
    assert info["scheme"] == "map" and len(info["map_file_roles"]) == 20
    # a partial map on top of a table: one renamed joint
    text2 = figure_bvh(ch, X, mixamo()).replace("mixamorig:LeftForeArm", "L_elbow_custom")
    path.write_text(json.dumps({"format": "posetrace-joint-map", "version": 1,
                                "joints": {"left_forearm": "L_elbow_custom"}}))  # fmt: skip
    info = {}
    bvh_to_poses(parse_bvh(text2, "m.bvh"), ch, joint_map=load_joint_map(path), info=info)
    assert info["scheme"] == "mixamo" and info["roles"]["left_forearm"] == ["L_elbow_custom"]


@pytest.mark.parametrize(
    "change,message",
    [
        (lambda d: d.update(format="other"), r"field 'format': expected 'posetrace-joint-map', got 'other'"),
        (lambda d: d.update(version=2), r"field 'version': unsupported 2 \(this posetrace reads 1\)"),
        (lambda d: d.update(version=True), r"field 'version': unsupported True"),
        (lambda d: d.update(extra=1), r"unknown field 'extra'"),
        (lambda d: d.update(scheme="maya"), r"scheme: must be 'auto', 'none' or one of"),
        (lambda d: d.update(up="x"), r"up: must be 'y' or 'z'"),
        (lambda d: d.update(joints=[]), r"joints: must be an object"),
        (lambda d: d["joints"].update(left_elbow="x"), r"joints.left_elbow: unknown role \(roles: hips"),
        (lambda d: d["joints"].update(head=["a", "b"]), r"joints.head: must be a joint name, not list"),
        (lambda d: d["joints"].update(spine=[1, 2]), r"joints.spine: a list of joint names"),
        (lambda d: d["joints"].update(spine=[]), r"joints.spine: an empty list"),
        (lambda d: d["joints"].update(head="pelvis_jnt"), r"joints.head: joint 'pelvis_jnt' is already joints.hips"),
        (lambda d: d["joints"].update(head=" "), r"joints.head: an empty joint name"),
        (lambda d: d.update(ignore="x"), r"ignore: must be a list of joint names"),
        (lambda d: d.update(ignore=["skull"]), r"ignore: joint 'skull' is also joints.head"),
    ],
)  # fmt: skip
def test_joint_map_errors_name_the_field(tmp_path, change, message):
    d = custom_map()
    change(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(MocapFormatError, match=message) as ei:
        load_joint_map(path)
    assert ei.value.source == str(path)


def test_joint_map_file_problems(ch, tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"format": "posetrace-joint-map",\n "version": 1,,}')
    with pytest.raises(MocapFormatError, match=r"m.json:2: not valid JSON"):
        load_joint_map(path)
    path.write_text("[1, 2]")
    with pytest.raises(MocapFormatError, match="a joint mapping is a JSON object, got list"):
        load_joint_map(path)
    with pytest.raises(MocapFormatError, match="cannot read"):
        load_joint_map(tmp_path / "missing.json")
    # a joint the skeleton does not have: named, with the near miss
    d = custom_map()
    d["joints"]["head"] = "Skull"
    path.write_text(json.dumps(d))
    text = figure_bvh(ch, upright_poses(ch, np.random.default_rng(1), 2), custom_skeleton())
    with pytest.raises(
        MocapFormatError,
        match=r"joints.head: no joint 'Skull' in this skeleton \(did you mean 'skull'\?\)",
    ) as ei:
        bvh_to_poses(parse_bvh(text, "c.bvh"), ch, joint_map=load_joint_map(path))
    assert ei.value.source == "c.bvh"


# --------------------------------------------------------------------------- a file written by another tool


def test_a_file_bvhio_writes_reads_without_nan(ch, tmp_path):
    """bvhio builds the skeleton from joints with their own rest orientations (bone
    along Y, as Blender keeps them), an A-pose rest, twist bones and fingers, and writes
    the BVH its way (world-aligned offsets, ZXY channels, position channels only where
    a joint moves, no channels on joints that never turn)."""
    bvhio = pytest.importorskip("bvhio")
    glm = pytest.importorskip("glm")
    from core.retarget.figures import figure_rest_pose

    fig = humanoid(
        "bvhio-figure", hips="Hips",
        spine=[("Spine", ("lowerback", 0.3), "spine"), ("Chest", ("thorax", 0.2), "spine")],
        neck=[("Neck", ("lowerneck", 0.3), "neck")], head="Head", head_end="HeadEnd",
        limbs={"shoulder": "{Side}Shoulder", "upperarm": "{Side}UpperArm",
               "upperarm_twist": "{Side}UpperArmTwist", "forearm": "{Side}LowerArm",
               "forearm_twist": "{Side}LowerArmTwist", "hand": "{Side}Hand",
               "index": "{Side}IndexProximal", "middle": "{Side}MiddleProximal",
               "thumb": "{Side}ThumbProximal", "thigh": "{Side}UpperLeg", "shin": "{Side}LowerLeg",
               "foot": "{Side}Foot", "toe": "{Side}Toes"},
        rest="apose", arm_drop=35.0, legs=1.04, upper=0.96,
    )  # fmt: skip
    # the figure's world rest positions and per-frame world rotations, from our writer's
    # text read back (the motion); bvhio then rebuilds it from scratch with its own rests
    rng = np.random.default_rng(13)
    X = upright_poses(ch, rng, 25, spread=0.35)
    ours = parse_bvh(figure_bvh(ch, X, fig), "ours.bvh")
    from core.mocap.bvh import bvh_world_transforms
    from core.retarget.retarget import zero_pose as _zero_pose

    P, W = bvh_world_transforms(ours)
    P0 = _zero_pose(ours.skeleton)
    sk = ours.skeleton
    joints = []
    for j in range(sk.num_joints):
        bone = next((P0[k] - P0[j] for k in sk.children(j)), np.zeros(3))
        # a rest orientation with Y along the bone (Blender's convention)
        if np.linalg.norm(bone) < 1e-9:
            joints.append(np.eye(3))
            continue
        R = Rotation.align_vectors([bone / np.linalg.norm(bone)], [[0.0, 1.0, 0.0]])[0]
        joints.append(R.as_matrix())
    nodes = []
    for j, name in enumerate(sk.names):
        p = sk.parents[j]
        Rw = joints[j]
        if p < 0:
            pos, rot = P0[j], Rw
        else:
            pos = joints[p].T @ (P0[j] - P0[p])
            rot = joints[p].T @ Rw
        q = Rotation.from_matrix(rot).as_quat()  # x y z w
        node = bvhio.Joint(
            name,
            restPose=bvhio.Transform(
                position=glm.vec3(*pos), rotation=glm.quat(q[3], q[0], q[1], q[2])
            ),
        )
        if p >= 0:
            nodes[p].attach(node, keep=None)
        nodes.append(node)
    root = nodes[0]
    root.loadRestPose(recursive=True)
    for f in range(len(X)):
        root.loadRestPose(recursive=True)
        for j, node in enumerate(nodes):
            Rw = W[f, j] @ joints[j]
            q = Rotation.from_matrix(Rw).as_quat()
            node.RotationWorld = glm.quat(q[3], q[0], q[1], q[2])
            if j == 0:
                node.PositionWorld = glm.vec3(*P[f, 0])
        root.writePose(f, recursive=True)
    path = tmp_path / "bvhio.bvh"
    bvhio.writeHierarchy(str(path), root, 1 / 30, len(X) - 1)
    text = path.read_text()
    assert "Zrotation Xrotation Yrotation" in text
    motion = parse_bvh(text, str(path))
    assert motion.num_frames >= len(X) - 1
    info: dict = {}
    Y, _ = bvh_to_poses(motion, ch, info=info)
    assert np.all(np.isfinite(Y))
    n = min(len(Y), len(X))
    d = np.linalg.norm(forward_batch(ch, X[:n]) - forward_batch(ch, Y[:n]), axis=2)
    print(
        "bvhio file:",
        info["scheme"],
        info["rest"],
        f"mean {100 * d.mean():.2f} cm, max {100 * d.max():.2f} cm",
    )
    assert info["unmapped"] == [] and "A-pose" in info["rest"]
    assert d.mean() < 0.02  # the figure's own losses: spine and neck with fewer joints
    assert figure_rest_pose(ch, fig) is not None


# --------------------------------------------------------------------------- the foreign figures


@pytest.mark.parametrize("name", list(FIGURES))
def test_the_evaluation_figures_read_back(ch, name):
    """The figures of the foreign test sets: recognised, nothing unmapped, and on their
    realistic spines the poses come back within a few centimetres."""
    X = upright_motion(ch, np.random.default_rng(14), 40, spread=0.3)
    info: dict = {}
    Y, first = bvh_to_poses(parse_bvh(figure_bvh(ch, X, FIGURES[name]), name), ch, info=info)
    d = np.linalg.norm(forward_batch(ch, X) - forward_batch(ch, Y), axis=2)
    assert info["unmapped"] == [] and np.all(np.isfinite(Y))
    assert d.mean() < 0.03
    assert re.match(r"(the skeleton's zero pose|frame 0) \([TA]-pose\)", info["rest"])


# --------------------------------------------------------------------------- real files


def _first_clips(cmu_data, archive: str, n: int):
    from core.mocap.sources import iter_source_files

    out = []
    for sf in iter_source_files(cmu_data / archive):
        out.append(parse_bvh(sf.data, sf.label))
        if len(out) == n:
            break
    return out


@pytest.mark.slow
def test_real_cmu_conversions_through_the_general_path(ch, cmu_data, tmp_path):
    """CMU's BVH conversions have their own exact paths; read as foreign skeletons
    (their names by the tables, calibrated on their T-pose frame) they come out close:
    what is left is each subject's own bone directions (MotionBuilder-friendly: the
    general path matches the source's geometry, the exact path copies rotations) and
    the Daz figure's joint centres, which are not in line in its T-pose. Measured on
    the first 6 clips of each: mean 2.2 cm (MotionBuilder), 4.2 cm (Daz) and 3.3 cm
    with the Daz figure's limbs taken as straight (``straight_limbs``)."""
    from core.retarget.retarget import foreign_bvh_to_poses

    res = {}
    for archive, straight in (("cmu-bvh-mb2.tar.xz", False), ("cmu-bvh-daz.tar.xz", False),
                              ("cmu-bvh-daz.tar.xz", True)):  # fmt: skip
        errs = []
        for m in _first_clips(cmu_data, archive, 6):
            X, first = bvh_to_poses(m, ch)
            info: dict = {}
            Y = foreign_bvh_to_poses(m, ch, rest_frame=0, info=info, straight_limbs=straight)
            assert np.all(np.isfinite(Y)) and info["unmapped"] == [], m.source
            assert info["scheme"] == ("daz" if "daz" in archive else "motionbuilder")
            Y = Y[first:]
            errs.append(
                np.linalg.norm(forward_batch(ch, X[::5]) - forward_batch(ch, Y[::5]), axis=2)
            )
        res[(archive, straight)] = 100 * float(np.mean(np.concatenate([e.ravel() for e in errs])))
    print(res)
    assert res[("cmu-bvh-mb2.tar.xz", False)] < 3.0
    assert res[("cmu-bvh-daz.tar.xz", True)] < res[("cmu-bvh-daz.tar.xz", False)] < 5.0


def test_straight_limbs_calibrates_forearms_and_shins_along_the_upper_bones(ch, tmp_path):
    """A figure whose joint centres are not in line at its rest (as a Daz figure's: the
    wrist 17 degrees in front of the forearm line) while its rotations are those of a
    straight arm: at face value the rest's elbow counts as bent (every frame's elbow
    comes back 17 degrees off); with straight_limbs it counts as straight."""
    fig = mixamo()
    X = share_chain(
        ch, upright_poses(ch, np.random.default_rng(20), 10), ("lowerneck", "upperneck")
    )
    text = figure_bvh(ch, X, fig)
    m = re.search(r"JOINT mixamorig:LeftHand\n(\s*)\{\n\s*OFFSET ([^\n]+)\n", text)
    off = np.array([float(v) for v in m.group(2).split()])
    bent = Rotation.from_rotvec(np.deg2rad(17) * np.array([0.0, 1.0, 0.0])).apply(off)
    text = text.replace(
        m.group(0), m.group(0).replace(m.group(2), " ".join(f"{v:.10g}" for v in bent))
    )
    path = tmp_path / "map.json"
    path.write_text(
        json.dumps({"format": "posetrace-joint-map", "version": 1, "straight_limbs": True})
    )
    info: dict = {}
    Y, _ = bvh_to_poses(parse_bvh(text, "s.bvh"), ch, joint_map=load_joint_map(path), info=info)
    assert info["up"] == "y" and info["scheme"] == "mixamo"
    elbow = ch.coord_names.index("lradius.rx")
    assert np.degrees(np.abs(Y[:, 6 + elbow] - X[:, 6 + elbow])).max() < 0.01
    Z, _ = bvh_to_poses(parse_bvh(text, "s.bvh"), ch)  # at face value
    d = np.degrees(np.abs(Z[:, 6 + elbow] - X[:, 6 + elbow]))
    assert d.min() > 5  # the rest's bend lands in every frame


@pytest.mark.parametrize(
    "leg,unit",
    [
        (83.0, "cm"),
        (0.83, "m"),
        (830.0, "mm"),
        (32.7, "inch"),
        (41.0, "cm or inch"),
        (8.0, "unknown"),
    ],
)
def test_the_unit_reported_is_what_the_legs_say(leg, unit):
    from core.retarget.retarget import unit_guess as _unit_guess

    assert _unit_guess(leg, 0.83) == unit  # a report: the root path is scaled by the legs anyway
