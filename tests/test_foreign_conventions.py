"""Foreign skeletons of other conventions (core.retarget.synthetic): read right, or
refused or warned, never silently wrong (issue 27).

The motion is smooth (random upright poses, interpolated) so that it bends elbows and
knees as motion capture does and frame 0 goes on into frame 1. The truth is the
character pose each frame was made from: the figures sit on the character's joints, so
the source's bone directions on the character's lengths are that pose
(:func:`core.retarget.synthetic.direction_truth`, checked here too).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import synth
from scipy.spatial.transform import Rotation

from core.body.kinematics import forward_batch
from core.errors import MocapFormatError
from core.mocap.bvh import bvh_world_transforms, parse_bvh
from core.retarget.figures import figure_bvh
from core.retarget.retarget import bvh_to_poses
from core.retarget.synthetic import CONVENTIONS, REPORTED_JOINTS, direction_truth, quadruped_bvh


def smooth_motion(ch, seed: int, keys: int = 6, per: int = 12, spread: float = 0.5) -> np.ndarray:
    """Random upright key poses (facing about one way), joined smoothly."""
    rng = np.random.default_rng(seed)
    K = synth.random_poses(ch, rng, keys, spread=spread)
    yaw = rng.uniform(-180, 180) + rng.normal(0, 20, keys)
    K[:, 3:6] = (
        Rotation.from_euler("y", yaw[:, None], degrees=True)
        * Rotation.from_rotvec(rng.normal(0, 0.08, (keys, 3)))
    ).as_rotvec()
    K[:, :3] = np.array([0.0, 1.0, 0.0]) + rng.normal(0, [0.3, 0.03, 0.3], (keys, 3))
    return synth.smooth_motion(K, per)


@pytest.fixture(scope="module")
def motion(ch):
    return smooth_motion(ch, 27)


def errors_cm(ch, X, Y, first: int = 0) -> dict[str, float]:
    """Max error (cm) of the reported joints, positions relative to the root."""
    G = forward_batch(ch, X)
    G = G - G[:, :1]
    Q = forward_batch(ch, Y)
    Q = Q - Q[:, :1]
    G = G[len(G) - len(Q) :]
    out = {}
    for key, joints in REPORTED_JOINTS.items():
        js = [ch.joint_index(j) for j in joints]
        e = 100 * np.linalg.norm(Q[:, js] - G[:, js], axis=2)
        out[key] = float(e.max())
        out[key + "_mean"] = float(e.mean())
    return out


HUMANS = [n for n, c in CONVENTIONS.items() if c.figure is not None]


@pytest.mark.parametrize("name", HUMANS)
def test_the_truth_is_the_pose_each_figure_was_made_from(ch, motion, name):
    fig = CONVENTIONS[name].figure
    m = parse_bvh(figure_bvh(ch, motion, fig), f"{name}.bvh")
    P, _ = bvh_world_transforms(m)
    if fig.up == "z":
        P = np.stack([P[..., 0], P[..., 2], -P[..., 1]], axis=-1)
    truth = direction_truth(ch, fig, P, m.skeleton.names)
    truth = truth[len(truth) - len(motion) :]
    G = forward_batch(ch, motion)
    G = G - G[:, :1]
    js = [ch.joint_index(j) for v in REPORTED_JOINTS.values() for j in v]
    assert np.abs(truth[:, js] - G[:, js]).max() < 1e-6


@pytest.mark.parametrize("name", [n for n in HUMANS if CONVENTIONS[n].expect != "refused"])
def test_every_accepted_convention_is_read_within_a_centimetre(ch, motion, name):
    """<= 1 cm mean and <= 3 cm max at wrists and ankles (the issue's targets; the same
    for knees), on a motion bending every elbow and knee. Before: Mixamo's vertical
    elbow hinges put the wrists 11 cm off on the held-out clips, the studio set's line
    zero pose was refused or calibrated on a mid-motion frame, Character1_ refused, CMU's
    names on another skeleton sent down CMU's exact path (ankles 24 cm)."""
    conv = CONVENTIONS[name]
    m = parse_bvh(figure_bvh(ch, motion, conv.figure), f"{name}.bvh")
    info: dict = {}
    Y, first = bvh_to_poses(m, ch, rest_frame=conv.rest_frame, info=info)
    e = errors_cm(ch, motion, Y, first)
    assert len(Y) == len(motion), info["rest"]  # frame 0 kept when it is motion
    for key in ("wrist", "ankle", "knee"):
        assert e[key + "_mean"] <= 1.0 and e[key] <= 3.0, (key, e, info["rest"])
    warned = " ".join(info["warnings"])
    if conv.expect == "warned":
        assert "read with left and right swapped" in warned
    elif conv.rest_frame is None:
        assert info["warnings"] == []
    if name == "cmu-names":
        assert info["scheme"] == "motionbuilder" and "not CMU's own" in info["note"]
    if name == "character1-prefix":
        assert info["scheme"] == "motionbuilder" and info["unmapped"] == []


def test_mixamo_elbow_hinges_are_matched_from_the_motion(ch, motion):
    """The character's elbow axis is 30 degrees from vertical in its T-pose; a Mixamo rig
    flexes about the vertical: the upper arm's calibration turns by that much, found from
    the positions (the flexion axis of the bent frames), and the hinge spread is 0 for a
    true hinge."""
    m = parse_bvh(figure_bvh(ch, motion, CONVENTIONS["mixamo"].figure), "mixamo.bvh")
    info: dict = {}
    bvh_to_poses(m, ch, info=info)
    hinges = info["calibration"]["hinges"]
    for side, sign in (("left", 1), ("right", -1)):
        h = hinges[f"{side}_elbow"]
        assert h["axis_from_motion"] and h["axis_spread_deg"] < 0.5
        assert abs(h["twist_deg"] - sign * 30.0) < 0.5
        assert abs(hinges[f"{side}_knee"]["twist_deg"]) < 0.5  # the knees agree already


def test_a_studio_zero_pose_that_is_a_line_is_derived_not_searched(ch, motion):
    """Every bone along its local X: the zero pose is a straight line and no frame is a
    T-pose. The rest is derived from the offsets and the motion and said so; with
    --rest-frame offsets the line is refused as a rest with a warning (it used to twist
    the feet by 130 degrees); no frame is dropped."""
    fig = CONVENTIONS["studio-localx"].figure
    m = parse_bvh(figure_bvh(ch, motion, fig), "studio.bvh")
    info: dict = {}
    Y, first = bvh_to_poses(m, ch, info=info)
    assert info["calibration"]["method"] == "derived" and first == 0
    assert info["rest"].startswith("derived from the offsets and the motion (no T- or A-pose")
    Y2, first2 = bvh_to_poses(m, ch, rest_frame="offsets", info=(i2 := {}))
    assert first2 == 0 and np.allclose(Y, Y2)
    assert i2["warnings"] and i2["warnings"][0].startswith(
        "--rest-frame offsets: the skeleton's zero pose is no T- or A-pose (legs"
    )


def test_a_t_pose_frame_0_is_dropped_only_when_the_motion_does_not_go_on_from_it(ch, motion):
    """Rigify-style exports put the rest as frame 0 before the motion: dropped. A capture
    that starts in its T-pose and moves on from it keeps frame 0 (it is motion)."""
    fig = CONVENTIONS["mixamo-restorient"].figure  # the T-pose as frame 0, then the motion
    Y, first = bvh_to_poses(parse_bvh(figure_bvh(ch, motion, fig), "r.bvh"), ch, info=(i := {}))
    assert first == 1 and len(Y) == len(motion) and i["calibration"]["frame_0_dropped"]
    assert i["rest"].endswith("a calibration frame before the motion (dropped)")
    # a clip that starts in the T-pose and moves smoothly away from it
    from core.retarget.common import standard_tpose
    from core.retarget.figures import figure_rest_pose

    rest = figure_rest_pose(ch, fig)
    start = np.array([(1 - t) * rest + t * motion[0] for t in np.linspace(0, 1, 10)])
    X = np.concatenate([start, motion])
    X[:10, :6] = motion[0, :6]
    assert standard_tpose(ch).shape == rest.shape
    stand = CONVENTIONS["mixamo"].figure  # rest in the zero pose
    m = parse_bvh(figure_bvh(ch, X, stand), "start.bvh")
    Y2, first2 = bvh_to_poses(m, ch, rest_frame=0, info=(i2 := {}))
    assert first2 == 0 and len(Y2) == len(X), i2["rest"]
    assert i2["rest"] == "frame 0 (T-pose), as given, part of the motion (kept)"


def test_swapped_sides_are_found_by_the_knees_and_feet_and_read_swapped(ch, motion):
    conv = CONVENTIONS["swapped-sides"]
    m = parse_bvh(figure_bvh(ch, motion, conv.figure), "swapped.bvh")
    info: dict = {}
    Y, _ = bvh_to_poses(m, ch, info=info)
    assert info["calibration"]["sides"].startswith("swapped in the file")
    assert info["roles"]["left_thigh"] == ["RightUpLeg"]  # the joint on the figure's left
    (w,) = info["warnings"]
    assert "the joints named left (LeftUpLeg, LeftArm) are on the figure's right" in w
    assert errors_cm(ch, motion, Y)["wrist"] < 1e-3
    # a joint mapping file that names the sides is believed: warned, not swapped
    from core.retarget.schemes import JointMap

    jm = JointMap("m.json", {"left_thigh": ("LeftUpLeg",), "right_thigh": ("RightUpLeg",)})
    bvh_to_poses(m, ch, joint_map=jm, info=(i2 := {}))
    assert i2["roles"]["left_thigh"] == ["LeftUpLeg"]
    assert i2["warnings"][0].endswith("not swapped, as the joint mapping file names the sides")


def test_a_human_clip_is_not_taken_for_swapped_or_for_a_quadruped(ch, motion):
    m = parse_bvh(figure_bvh(ch, motion, CONVENTIONS["mixamo"].figure), "ok.bvh")
    bvh_to_poses(m, ch, info=(info := {}))
    assert info["calibration"]["sides"].startswith("as named") and info["warnings"] == []


@pytest.mark.parametrize("rest_frame", [None, 0, "offsets"])
def test_a_quadruped_is_refused_as_no_human(ch, rest_frame):
    """A dog-sized quadruped with MotionBuilder names (front legs as arms): refused with
    the reason, whatever rest is given (with --rest-frame 0 it used to convert)."""
    m = parse_bvh(quadruped_bvh(90, seed=3), "dog.bvh")
    with pytest.raises(MocapFormatError, match="not a human skeleton") as ei:
        bvh_to_poses(m, ch, rest_frame=rest_frame)
    assert ei.value.source == "dog.bvh" and "quadruped" in str(ei.value)


def test_cmu_offsets_keep_the_exact_path_and_other_offsets_leave_it(ch, motion, tmp_path):
    from core.retarget.exact import has_cmu_offsets
    from core.retarget.export import write_character_bvh

    other = parse_bvh(figure_bvh(ch, motion, CONVENTIONS["cmu-names"].figure), "lab.bvh")
    assert not has_cmu_offsets(other, ch)
    write_character_bvh(tmp_path / "own.bvh", ch, motion[:3])  # CMU's limb directions
    assert has_cmu_offsets(parse_bvh((tmp_path / "own.bvh").read_text(), "own.bvh"), ch)


def test_data_inspect_reports_the_calibration_and_its_quality(ch, motion, tmp_path, capsys):
    from core.cli.main import main

    f = tmp_path / "studio.bvh"
    f.write_text(figure_bvh(ch, motion, CONVENTIONS["studio-localx"].figure))
    assert main(["data", "inspect", str(f), "--rest-frame", "0", "--json"]) == 0
    out = capsys.readouterr()
    cal = json.loads(out.out)["calibration"]
    assert cal["method"] == "derived" and cal["check"]["passed"] is False
    assert set(cal["hinges"]) == {"left_elbow", "right_elbow", "left_knee", "right_knee"}
    assert all(h["axis_from_motion"] for h in cal["hinges"].values())
    assert "posetrace: warning:" in out.err
    assert "--rest-frame 0: frame 0 is no T- or A-pose" in out.err
    assert main(["data", "inspect", str(f)]) == 0
    text = capsys.readouterr().out
    assert "calibration: derived" in text and "left elbow: flexion axis from" in text


def test_data_build_warns_of_a_clip_read_mostly_outside_the_joint_limits(ch, motion, tmp_path):
    """A skeleton read wrong shows as poses no body makes; data build drops them and used
    to say nothing (a studio set kept 21 of 416,845 frames, exit 0): now each such clip
    is named in a warning, and in the report."""
    from core.data.dataset import build_database
    from core.retarget.export import write_character_bvh

    X = motion.copy()
    X[:, 6 + ch.coords_of("head").start] = 2.9  # the head turned 166 degrees on the neck
    (tmp_path / "takes").mkdir()
    write_character_bvh(tmp_path / "takes" / "twisted.bvh", ch, X)
    write_character_bvh(tmp_path / "takes" / "fine.bvh", ch, motion)
    logged: list[str] = []
    db, rep = build_database(tmp_path / "takes", ch, fps=None, log=logged.append)
    (clip, w), *more = rep.warnings
    assert not more and clip == "twisted.bvh"
    assert w.startswith(f"{len(X)} of {len(X)} frames turn a joint past what a body can")
    assert any(m.startswith("warning: twisted.bvh: ") for m in logged)
    assert rep.as_dict()["warnings"] == [{"clip": "twisted.bvh", "warning": w}]


def test_eval_foreign_meets_every_expectation(ch, motion, capsys, tmp_path):
    """``posetrace eval --foreign --json`` on a small pose database (two clips of a
    held-out subject): every convention as expected, the JSON's keys as documented."""
    from core.cli.main import main
    from core.data.dataset import PoseDatabase

    X2 = smooth_motion(ch, 28)
    Xs = [motion, X2]
    db = PoseDatabase(
        poses=np.concatenate([X[:, 6:] for X in Xs]),
        root=np.concatenate([X[:, :6] for X in Xs]),
        clip=np.concatenate([np.full(len(X), i) for i, X in enumerate(Xs)]),
        frame=np.concatenate([np.arange(len(X)) for X in Xs]),
        clip_names=np.array(["02_01.amc", "02_02.amc"]),
        clip_subjects=np.array(["02", "02"]),
        clip_formats=np.array(["amc", "amc"]),
        clip_source_fps=np.array([120.0, 120.0]),
        fps=30.0,
        coordinate_names=np.array(ch.coord_names),
    )
    db.save(tmp_path / "poses.npz")
    assert main(["eval", "--foreign", "--data", str(tmp_path / "poses.npz"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["clips"] == 2 and res["frames"] == len(motion) + len(X2)
    assert res["targets_cm"] == {"mean": 1.0, "max": 3.0, "joints": ["wrist", "ankle"]}
    assert [r["name"] for r in res["conventions"]] == list(CONVENTIONS)
    assert res["summary"]["not_as_expected"] == []
    keys = {"name", "note", "rest_frame", "expect", "result", "clips_converted", "clips_refused",
            "clips_warned", "error_cm", "within_target", "refusals", "warnings", "calibration",
            "as_expected"}  # fmt: skip
    for r in res["conventions"]:
        assert set(r) == keys
        if r["error_cm"] is not None:
            assert set(r["error_cm"]) == {"wrist", "ankle", "knee"}
    quad = next(r for r in res["conventions"] if r["name"] == "quadruped")
    assert quad["result"] == "refused" and list(quad["refusals"])[0].startswith("not a human")
