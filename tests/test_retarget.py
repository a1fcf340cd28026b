"""Retargeting onto the character (core.retarget.retarget) and the character's BVH export.

* posetrace's own BVH: write -> read -> poses gives the same joint positions (1e-6 m),
  and an independent parser (bvhio) sees the same joints our FK computes.
* CMU's MotionBuilder-friendly BVH: the same pose read through the BVH path and
  through the ASF/AMC path lands on the same character pose (real data).
* Daz/Poser-friendly BVH: a synthetic Daz figure with its own proportions and rest
  frames is recovered exactly where the conversion is exact and within a few cm
  elsewhere; on real data, converted Daz clips look like AMC clips.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import synth
from scipy.spatial.transform import Rotation

from core.body.kinematics import forward, forward_batch, local_rotations_batch
from core.data.dataset import subject_of
from core.errors import MocapFormatError
from core.mocap.amc import bind_amc, parse_amc
from core.mocap.asf import parse_asf
from core.mocap.bvh import (
    bvh_local_transforms,
    bvh_world_transforms,
    format_bvh,
    parse_bvh,
    read_bvh,
)
from core.mocap.sources import iter_source_files
from core.retarget.export import write_character_bvh
from core.retarget.retarget import (
    CMU_TPOSE,
    MB2_MAP,
    amc_to_poses,
    bvh_to_poses,
    project_joint,
    project_local_rotations,
    tpose,
)


def max_joint_error(ch, X, Y) -> float:
    return float(np.abs(forward_batch(ch, X) - forward_batch(ch, Y)).max())


# --------------------------------------------------------------------------- projection


def test_projection_is_exact_for_rotations_the_joints_can_make(ch):
    """Every joint kind over its full range, saddles beyond +-90 degrees included."""
    rng = np.random.default_rng(0)
    X = np.zeros((500, ch.n_pose))
    X[:, 6:] = rng.uniform(-np.pi, np.pi, (500, ch.n_coords))
    A = local_rotations_batch(ch, X)
    Q = project_local_rotations(ch, A)
    Y = X.copy()
    Y[:, 6:] = Q
    np.testing.assert_allclose(local_rotations_batch(ch, Y), A, atol=1e-9)


def test_saddle_projection_beyond_ninety_degrees(ch):
    """scipy's Euler middle angle stops at 90 degrees; the saddle must not (was wrong:
    an ankle at rx -120 came back as rx -60 with the foot turned 180 degrees)."""
    j = ch.joint_index("lfoot")
    x = np.zeros(ch.n_pose)
    sl = ch.coords_of("lfoot")
    x[6 + sl.start : 6 + sl.stop] = np.deg2rad([-120.0, 100.0])
    A = local_rotations_batch(ch, x)[:, j]
    np.testing.assert_allclose(np.rad2deg(project_joint(ch, j, A))[0], [-120.0, 100.0], atol=1e-9)


def test_hinge_projection_drops_what_the_hinge_cannot_do(ch):
    j = ch.joint_index("ltibia")
    a = ch.joints[j].frame[:, 0]
    off_axis = np.cross(a, [0.0, 0.0, 1.0])
    R = Rotation.from_rotvec([0.7 * a + 0.05 * off_axis / np.linalg.norm(off_axis)]).as_matrix()
    assert abs(project_joint(ch, j, R)[0, 0] - 0.7) < 0.01


def test_tpose_matches_cmu_tpose_table(ch):
    x = tpose(ch)
    A = local_rotations_batch(ch, x)[0]
    for name, axis, deg in CMU_TPOSE:
        j = ch.joint_index(name)
        want = Rotation.from_euler(axis, deg, degrees=True).as_matrix()
        np.testing.assert_allclose(A[j], want, atol=1e-12, err_msg=name)
    P = forward(ch, x).positions
    for leg in ("ltibia", "rtibia"):  # legs vertical in the T-pose (to 1 degree)
        j = ch.joint_index(leg)
        d = P[j + 1] - P[j]
        assert np.degrees(np.arccos(-d[1] / np.linalg.norm(d))) < 1.5


# --------------------------------------------------------------------------- posetrace BVH


@pytest.fixture(scope="module")
def poses(ch):
    # full limit boxes: ankles reach 200 degrees, balls beyond pi
    return synth.random_poses(ch, np.random.default_rng(1), 120)


@pytest.mark.parametrize("unit,scale", [("cm", 100.0), ("m", 1.0)])
def test_character_bvh_round_trip(ch, poses, tmp_path, unit, scale):
    path = tmp_path / f"rt_{unit}.bvh"
    write_character_bvh(path, ch, poses, fps=24, unit=unit)
    motion = read_bvh(path)
    assert motion.skeleton.names[0] == "Hips" and len(motion.skeleton.names) == ch.n_joints
    assert motion.frame_time == pytest.approx(1 / 24)
    femur = motion.skeleton.offsets[motion.skeleton.index("LeftLeg")]
    np.testing.assert_allclose(femur, ch.joints[ch.joint_index("ltibia")].offset * scale, atol=1e-6)
    Y, first = bvh_to_poses(motion, ch)
    assert first == 0 and Y.shape == poses.shape
    assert max_joint_error(ch, poses, Y) < 1e-6


def bvhio_positions(path, frames):
    bvhio = pytest.importorskip("bvhio")
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    names = [j.Name for j, _, _ in layout]
    out = []
    for f in frames:
        root.loadPose(f)
        out.append([list(j.PositionWorld) for j, _, _ in layout])
    return names, np.array(out, dtype=float)


@pytest.mark.parametrize("unit,scale", [("cm", 100.0), ("m", 1.0)])
def test_character_bvh_agrees_with_bvhio(ch, poses, tmp_path, unit, scale):
    path = tmp_path / "b.bvh"
    write_character_bvh(path, ch, poses[:12], unit=unit)
    frames = [0, 3, 7, 11]
    names, theirs = bvhio_positions(path, frames)
    order = [ch.joint_index(next(j.name for j in ch.joints if j.bvh_name == n)) for n in names]
    ours = forward_batch(ch, poses[frames])[:, order] * scale
    np.testing.assert_allclose(theirs, ours, atol=1e-4 * scale)  # 0.1 mm; bvhio is float32


def test_unknown_bvh_skeleton_is_refused(ch, tmp_path):
    text = format_bvh(
        ["pelvis", "spine"], [-1, 0], np.array([[0, 0, 0], [0, 1, 0]]), None,
        np.zeros((2, 3)), np.broadcast_to(np.eye(3), (2, 2, 3, 3)), 1 / 30,
    )  # fmt: skip
    with pytest.raises(MocapFormatError, match="too few joints map onto the character") as ei:
        bvh_to_poses(parse_bvh(text, "odd.bvh"), ch)
    assert ei.value.source == "odd.bvh"
    assert "missing head (Head), left_upperarm" in str(ei.value) and "--map" in str(ei.value)


# --------------------------------------------------------------------------- Daz, synthetic


def test_synthetic_daz_figure_is_recovered_where_the_mapping_is_exact(ch):
    """Rest offsets, proportions, hip position and rest frames all differ from the
    character's: only the calibration on the reference frame can undo that. With the
    lower spine and neck turning half-way (what the converter assumes for the joints
    the Daz figure lacks), the poses come back exactly."""
    rng = np.random.default_rng(2)
    X = synth.split_evenly(ch, synth.random_poses(ch, rng, 40, spread=0.6))
    text = synth.daz_bvh(ch, X, rng)
    motion = parse_bvh(text, "daz.bvh")
    sk = motion.skeleton
    assert sk.channels[0][3:] == ("Zrotation", "Yrotation", "Xrotation")
    assert sk.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    # the reference frame really is far from the rest pose: calibration matters
    ref = motion.frames[0, 6:].reshape(-1, 3)
    assert np.abs(ref).max() > 20.0 and np.all(motion.frames[0, 3:6] == 0)
    Y, first = bvh_to_poses(motion, ch)
    assert first == 1 and len(Y) == len(X)
    assert max_joint_error(ch, X, Y) < 1e-6


def test_synthetic_daz_general_poses_within_a_few_centimetres(ch):
    rng = np.random.default_rng(3)
    X = synth.random_poses(ch, rng, 60, spread=0.5)
    Y, _ = bvh_to_poses(parse_bvh(synth.daz_bvh(ch, X, rng), "daz.bvh"), ch)
    d = np.linalg.norm(forward_batch(ch, X) - forward_batch(ch, Y), axis=2)
    assert d.mean() < 0.03  # measured 0.017 m: the spine and neck split
    # limbs below the hips and from the collar bones outwards turn exactly as given
    for name in ("ltibia", "rtibia", "lradius", "rradius", "lfoot", "rfoot"):
        sl = ch.coords_of(name)
        np.testing.assert_allclose(
            Y[:, 6 + sl.start : 6 + sl.stop], X[:, 6 + sl.start : 6 + sl.stop], atol=1e-6
        )


def test_daz_without_reference_frame_is_read_as_any_daz_figure_and_without_joints_refused(ch):
    rng = np.random.default_rng(4)
    X = synth.random_poses(ch, rng, 3, spread=0.3)
    text = synth.daz_bvh(ch, X, rng)
    motion = parse_bvh(text, "daz.bvh")
    no_ref = parse_bvh(text, "noref.bvh")
    no_ref.frames = no_ref.frames[1:]  # frame 1 now has a rotated root: not a reference
    info: dict = {}
    Y, first = bvh_to_poses(no_ref, ch, info=info)  # not CMU's: the general path
    assert info["scheme"] == "daz" and "not CMU's own" in info["note"]
    assert first == 0 and Y.shape == (3, ch.n_pose) and np.all(np.isfinite(Y))
    broken = text.replace("lShin", "lCalf")
    with pytest.raises(MocapFormatError, match="lShin") as ei:
        bvh_to_poses(parse_bvh(broken, "partial.bvh"), ch)
    assert ei.value.source == "partial.bvh"
    assert bvh_to_poses(motion, ch)[0].shape == (3, ch.n_pose)


# --------------------------------------------------------------------------- real data

MB2_FILES = ("bvh_mb2/06/06_13.bvh", "bvh_mb2/06/06_02.bvh", "bvh_mb2/07/07_12.bvh")
AMC_SUBJECTS = ("07", "16", "35", "39")  # walks (07, 35, 39), walks, runs and jumps (16)


@pytest.fixture(scope="module")
def cmu(cmu_data, ch):
    """One pass over each archive: ASF of subjects 06/07, AMC clips of a few subjects
    (as poses at 30 fps), the MotionBuilder files above, and every Daz file."""
    out = {"asf": {}, "amc": {}, "mb2": {}, "daz": {}}
    asfs, amcs = {}, []
    for sf in iter_source_files(cmu_data / "cmu-asfamc.tar.xz"):
        subj = subject_of(sf.relpath)
        if sf.suffix == ".asf" and subj in ("06", "07", *AMC_SUBJECTS):
            asfs[subj] = parse_asf(sf.text(), sf.label)
        elif sf.suffix == ".amc" and subj in AMC_SUBJECTS:
            amcs.append(sf)
    out["asf"] = asfs
    for sf in amcs:
        asf = asfs[subject_of(sf.relpath)]
        X = amc_to_poses(asf, bind_amc(parse_amc(sf.text(), sf.label), asf), ch)
        out["amc"][sf.relpath] = X[::4]
    for sf in iter_source_files(cmu_data / "cmu-bvh-mb2.tar.xz"):
        if sf.relpath in MB2_FILES:
            out["mb2"][sf.relpath] = parse_bvh(sf.data, sf.label)
    for sf in iter_source_files(cmu_data / "cmu-bvh-daz.tar.xz"):
        out["daz"][sf.relpath] = parse_bvh(sf.data, sf.label)
    return out


def asf_fk_positions(asf, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """World bone *start* positions of an ASF skeleton (ASF units), independently of the
    character: M_b = M_parent C_b R_b C_b^T, a bone runs along M_b direction * length."""
    root = values["root"]
    F = len(root)
    Mroot = Rotation.from_euler("ZYX", root[:, [5, 4, 3]]).as_matrix()  # R = Rz Ry Rx
    M, end, start = {"root": Mroot}, {"root": root[:, :3]}, {}
    for name in asf.topological_order():
        b, par = asf.bones[name], asf.parents[name]
        R = np.broadcast_to(np.eye(3), (F, 3, 3))
        v = values.get(name)
        for k, d in enumerate(b.dofs):
            if v is not None and d.startswith("r"):
                R = Rotation.from_euler(d[1], v[:, k : k + 1]).as_matrix() @ R
        C = b.axis_matrix()
        M[name] = M[par] @ C @ R @ C.T
        start[name] = end[par]
        end[name] = end[par] + np.einsum("fij,j->fi", M[name], b.direction * b.length)
    return start


def mb2_to_amc_values(motion, asf, first: int) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """AMC values (radians, ASF units) from an MB2 BVH's local rotations A: the ASF
    rotation is R = C^T A C; returns the values and, for bones with fewer than three
    DOFs, how far R is from what those DOFs can make (max |R - R_dofs|)."""
    from core.retarget.retarget import dof_rotation as _dof_rotation

    _, Rl = bvh_local_transforms(motion)
    names = motion.skeleton.names
    fr = motion.frames[first:]
    vals = {"root": np.concatenate([fr[:, 0:3], np.deg2rad(fr[:, [5, 4, 3]])], axis=1)}
    resid = {}
    for bone, src in MB2_MAP.items():
        if bone == "root":
            continue
        b = asf.bones[bone]
        C = b.axis_matrix()
        R = np.einsum("ji,fjk,kl->fil", C, Rl[first:, names.index(src)], C)
        axes = "".join(d[1].upper() for d in b.dofs)
        third = "".join(a for a in "XYZ" if a not in axes)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            ang = Rotation.from_matrix(R).as_euler((axes[::-1] + third)[:3])[:, : len(axes)]
        v = ang[:, ::-1]  # dof order: first applied first
        vals[bone] = v
        if len(axes) < 3:
            resid[bone] = float(np.abs(_dof_rotation(b.dofs, v) - R).max())
    return vals, resid


@pytest.mark.slow
@pytest.mark.parametrize("relpath", MB2_FILES)
def test_mb2_bvh_and_its_asf_amc_reading_land_on_the_same_pose(ch, cmu, relpath):
    """Two formats, one pose. MB2 local rotations are C R C^T of the subject's ASF: the
    knee, ankle and elbow rotations it holds are ones the ASF's few DOFs can make (to
    the file's 6 digits); written as an AMC for the real ASF and read through the AMC
    path, they give the character pose the BVH path gives; and the ASF's own FK of that
    AMC puts the legs where the BVH puts them (independent of the character)."""
    motion = cmu["mb2"][relpath]
    asf = cmu["asf"][subject_of(relpath)]
    X_bvh, first = bvh_to_poses(motion, ch)
    assert first == (2 if relpath.endswith("07_12.bvh") else 1)  # 07_12: a 2nd zero frame
    vals, resid = mb2_to_amc_values(motion, asf, first)
    assert max(resid.values()) < 1e-5, resid
    # the reference frame is the T-pose the Daz calibration assumes
    A0 = bvh_local_transforms(motion)[1][0]
    At = local_rotations_batch(ch, tpose(ch))[0]
    names = motion.skeleton.names
    for bone, src in MB2_MAP.items():
        np.testing.assert_allclose(A0[names.index(src)], At[ch.joint_index(bone)], atol=1e-6)
    # AMC path: text with the real ASF (angles back in degrees)
    deg = {k: v.copy() for k, v in vals.items()}
    for k, v in deg.items():
        if k == "root":
            v[:, 3:] = np.rad2deg(v[:, 3:])
        else:
            deg[k] = np.rad2deg(v)
    text = synth.format_amc(deg, order=list(deg))
    X_amc = amc_to_poses(asf, bind_amc(parse_amc(text, "from_mb2.amc"), asf), ch)
    assert X_amc.shape == X_bvh.shape
    assert max_joint_error(ch, X_bvh, X_amc) < 1e-6
    # independent: the ASF's own kinematics vs the BVH's joint positions (legs)
    starts = asf_fk_positions(asf, vals)
    P, _ = bvh_world_transforms(motion)
    for bone, joint in (("lfemur", "LeftUpLeg"), ("ltibia", "LeftLeg"), ("lfoot", "LeftFoot"),
                        ("rtibia", "RightLeg"), ("rtoes", "RightToeBase")):  # fmt: skip
        np.testing.assert_allclose(starts[bone], P[first:, names.index(joint)], atol=1e-3)


def clip_stats(ch, clips: dict[str, np.ndarray]) -> dict[str, float]:
    X = np.concatenate(list(clips.values()))
    P = forward_batch(ch, X)
    q = np.degrees(X[:, 6:])
    ci = ch.coord_names.index
    J = ch.joint_index
    feet = [J("lfoot"), J("ltoes"), J("rfoot"), J("rtoes")]
    return {
        "frames": len(X),
        "knee_min": float(q[:, [ci("ltibia.rx"), ci("rtibia.rx")]].min()),
        "elbow_min": float(q[:, [ci("lradius.rx"), ci("rradius.rx")]].min()),
        "foot_p1": float(np.percentile(P[:, feet, 1].min(axis=1), 1)),
        "head_above_pelvis": float((P[:, J("head"), 1] > P[:, 0, 1]).mean()),
    }


@pytest.mark.slow
def test_real_daz_clips_look_like_amc_clips(ch, cmu):
    daz = {}
    for rel, motion in cmu["daz"].items():
        X, first = bvh_to_poses(motion, ch)
        assert first == 1, rel
        daz[rel] = X[::4]
    assert len(daz) == 46
    amc = clip_stats(ch, cmu["amc"])
    on_floor = {k: v for k, v in daz.items() if subject_of(k) != "94"}
    d = clip_stats(ch, on_floor)
    print("AMC", amc, "\nDaz", d)
    for s in (amc, d):
        assert s["knee_min"] < 10 and s["elbow_min"] < 10
        assert -0.05 <= s["foot_p1"] <= 0.1
        assert s["head_above_pelvis"] > 0.99
    # walking (subject 12) bends the knees as walking AMC clips do
    ci = ch.coord_names.index
    knees = [ci("ltibia.rx"), ci("rtibia.rx")]

    def knee_pct(clips):
        return np.percentile(
            np.degrees(np.concatenate(list(clips.values()))[:, 6:][:, knees]), [50, 95]
        )

    walk_daz = knee_pct({k: v for k, v in daz.items() if subject_of(k) == "12"})
    walk_amc = knee_pct(
        {k: v for k, v in cmu["amc"].items() if subject_of(k) in ("07", "35", "39")}
    )
    print("walking knee p50/p95: Daz 12", walk_daz, "AMC 07/35/39", walk_amc)
    np.testing.assert_allclose(walk_daz, walk_amc, atol=10)


@pytest.mark.slow
def test_real_daz_indian_dance_keeps_its_sources_floor(ch, cmu):
    """Subject 94's source figure itself goes 14 cm below its floor: the conversion must
    follow the source (ankle heights scaled by leg length), not invent a floor."""
    from core.retarget.retarget import tpose as _tpose

    pT = forward(ch, _tpose(ch)).positions
    J = ch.joint_index
    leg_char = np.linalg.norm(pT[J("ltibia")] - pT[J("lfemur")]) + np.linalg.norm(
        pT[J("lfoot")] - pT[J("ltibia")]
    )
    n = 0
    for rel, motion in cmu["daz"].items():
        if subject_of(rel) != "94":
            continue
        X, first = bvh_to_poses(motion, ch)
        P, _ = bvh_world_transforms(motion)
        I = motion.skeleton.index
        leg = np.linalg.norm(P[0, I("lShin")] - P[0, I("lThigh")]) + np.linalg.norm(
            P[0, I("lFoot")] - P[0, I("lShin")]
        )
        src = P[first:, [I("lFoot"), I("rFoot")], 1].min(axis=1) * leg_char / leg
        conv = forward_batch(ch, X)[:, [J("lfoot"), J("rfoot")], 1].min(axis=1)
        assert abs(np.percentile(conv, 1) - np.percentile(src, 1)) < 0.06, rel
        n += 1
    assert n == 7
