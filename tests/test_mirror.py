"""Mirroring poses left <-> right (core.body.mirror) and fitting a joint's coordinates to a
rotation (core.body.joint_fit), on poses from the prior and, when built, the pose database."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from core.body import kinematics as K
from core.body import mirror
from core.body.joint_fit import fit_coordinates, local_rotation
from core.body.skeleton import PHOTO_JOINTS, Character
from core.prior.sample import sample_poses

DATABASE = Path(__file__).resolve().parents[2] / "poses.npz"  # posetrace data build ... -o


@pytest.fixture(scope="module")
def poses(ch, prior):
    """Natural poses: the prior's samples, turned and placed anywhere, and database
    poses when the database is there."""
    rng = np.random.default_rng(0)
    X = sample_poses(prior, ch, 150, random_state=1).X.copy()
    X[:, :3] = rng.normal(0, 1.0, (len(X), 3))
    X[:, 3:6] = rng.normal(0, 0.8, (len(X), 3))  # any heading, lean and tilt
    if DATABASE.is_file():
        from core.data.dataset import PoseDatabase

        db = PoseDatabase.load(DATABASE)
        idx = np.random.default_rng(1).choice(len(db.pose_vectors), 150, replace=False)
        X = np.vstack([X, db.pose_vectors[idx]])
    return X


def symmetric(ch: Character) -> Character:
    """The character made exactly left/right symmetric (each pair's bones averaged,
    the middle's in the sagittal plane): what exact reflections need."""
    S0 = mirror.S0
    m = mirror.joint_mirror_map(ch)
    joints = []
    for j, jt in enumerate(ch.joints):
        o = ch.joints[m[j]]
        if m[j] == j:
            bone, off = jt.bone * [0, 1, 1], jt.offset * [0, 1, 1]
        else:
            bone, off = 0.5 * (jt.bone + S0 @ o.bone), 0.5 * (jt.offset + S0 @ o.offset)
        joints.append(replace(jt, bone=bone, offset=off))
    return Character(joints, ch.lower.copy(), ch.upper.copy(), {"test": "symmetric"})


def angle(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))


def test_fit_coordinates_is_exact_for_rotations_a_joint_can_make(ch):
    rng = np.random.default_rng(0)
    for j, jt in enumerate(ch.joints):
        if jt.kind in ("rigid", "free"):
            continue
        s = ch.coords_of(jt.name)
        for _ in range(20):
            q = rng.uniform(ch.lower[s], ch.upper[s])
            A = local_rotation(ch, j, q)
            q2 = fit_coordinates(ch, j, A, q0=np.zeros(jt.n_coords))
            assert angle(local_rotation(ch, j, q2), A) < 1e-7, jt.name
            assert np.all(q2 >= ch.lower[s]) and np.all(q2 <= ch.upper[s])
    # and the nearest it can make otherwise: a hinge keeps the part about its axis
    j = ch.joint_index("ltibia")
    a = ch.joints[j].frame[:, 0]
    other = np.cross(a, [0.0, 1.0, 0.0])
    from core.geometry.rotations import rotvec_to_matrix

    A = rotvec_to_matrix(a * 0.8) @ rotvec_to_matrix(other / np.linalg.norm(other) * 0.3)
    assert fit_coordinates(ch, j, A)[0] == pytest.approx(0.8, abs=0.05)


def test_local_rotation_agrees_with_kinematics(ch, poses):
    A = K.local_rotations(ch, poses[0])
    for j, jt in enumerate(ch.joints):
        if jt.kind in ("ball", "hinge", "saddle"):
            q = poses[0][6:][ch.coords_of(jt.name)]
            assert np.abs(local_rotation(ch, j, q) - A[j]).max() < 1e-12, jt.name


def test_mirroring_twice_is_the_identity(ch, poses):
    clipped = 0
    for x in poses:
        once = mirror.mirror_pose(ch, x, limits=False)
        twice = mirror.mirror_pose(ch, once, limits=False)
        P, P2 = K.joint_positions(ch, x), K.joint_positions(ch, twice)
        assert np.abs(P2 - P).max() < 1e-6
        assert np.abs(twice[6:] - x[6:]).max() < 1e-6 and np.array_equal(twice[:3], x[:3])
        R, R2 = (K.world_transforms(ch, v)[1][0] for v in (x, twice))
        assert np.abs(R2 - R).max() < 1e-9
        inside = mirror.mirror_pose(ch, x)
        clipped += not np.allclose(inside, once)
    # with the limits kept, the same except where the other side's limits are tighter
    assert clipped < 0.1 * len(poses), clipped


def test_mirrored_poses_respect_the_limits(ch, poses):
    for x in poses:
        q = mirror.mirror_pose(ch, x)[6:]
        assert np.all(q >= ch.lower - 1e-12) and np.all(q <= ch.upper + 1e-12)


def test_mirrored_joints_are_the_reflection_of_the_originals(ch, poses):
    """Within 1 mm on a left/right symmetric character (exact math); on the shipped
    character, whose left and right bones differ by up to 6 mm, within what that
    asymmetry accumulates along a chain."""
    sym = symmetric(ch)
    m = mirror.joint_mirror_map(ch)
    worst = {}
    for who, c in (("symmetric", sym), ("shipped", ch)):
        err = []
        for x in poses:
            S, c0 = mirror.sagittal_reflection(c, x)
            P = K.joint_positions(c, x)
            Pm = K.joint_positions(c, mirror.mirror_pose(c, x, limits=False))
            reflected = (P - c0) @ S.T + c0
            err.append(np.linalg.norm(Pm[m] - reflected, axis=1).max())
        worst[who] = max(err)
    assert worst["symmetric"] < 1e-3, worst
    assert worst["shipped"] < 0.03, worst


def test_the_pelvis_keeps_its_place_and_heading(ch, poses):
    for x in poses[:50]:
        y = mirror.mirror_pose(ch, x)
        assert np.allclose(y[:3], x[:3])
        f = K.world_transforms(ch, x)[1][0][:, 2]
        g = K.world_transforms(ch, y)[1][0][:, 2]
        fh, gh = f * [1, 0, 1], g * [1, 0, 1]
        if np.linalg.norm(fh) > 0.3:  # heading defined
            cos = fh @ gh / np.linalg.norm(fh) / np.linalg.norm(gh)
            assert cos > 1 - 1e-9
            assert f[1] == pytest.approx(g[1], abs=1e-9)  # leaning forward stays forward


def test_a_raised_left_arm_becomes_a_raised_right_arm(ch, prior):
    x = sample_poses(prior, ch, 1, random_state=5).X[0].copy()
    x[3:6] = 0.0
    s = ch.coords_of("lhumerus")
    x[6:][s] = ch.rest_coordinates()[s]  # the left arm straight out (T), the right down
    y = mirror.mirror_pose(ch, x)
    P = K.joint_positions(ch, y)
    rh, lh = ch.joint_index("rhand"), ch.joint_index("lhand")
    rs = ch.joint_index("rhumerus")
    assert P[rh, 1] == pytest.approx(P[rs, 1], abs=0.06)  # right hand at shoulder height
    assert P[lh, 1] < P[rs, 1] - 0.3  # left arm down now


def test_mirror_limb_copies_one_limb_mirrored(ch, poses):
    S0 = mirror.S0
    for limb in ("left_arm", "right_leg"):
        dest = mirror.mirror_limb_name(limb)
        src = mirror.limb_joints(ch, limb)
        dst = set(mirror.limb_joints(ch, dest))
        m = mirror.joint_mirror_map(ch)
        for x in poses[:40]:
            y = mirror.mirror_limb(ch, x, limb, limits=False)
            A, B = K.local_rotations(ch, x), K.local_rotations(ch, y)
            for j in src:
                assert np.abs(B[m[j]] - S0 @ A[j] @ S0).max() < 1e-8
            untouched = [k for k in range(ch.n_joints) if k not in dst and ch.joints[k].n_coords]
            for k in untouched:
                assert np.abs(B[k] - A[k]).max() < 1e-12
            # copying the copy back leaves the source limb as it was
            back = mirror.mirror_limb(ch, y, dest, limits=False)
            assert np.abs(back - y).max() < 1e-8
    # on a symmetric figure with a straight trunk the copy is the reflection
    sym = symmetric(ch)
    x = poses[3].copy()
    x[3:6] = 0.0
    for name in ("lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head"):
        x[6:][sym.coords_of(name)] = sym.rest_coordinates()[sym.coords_of(name)]
    y = mirror.mirror_limb(sym, x, "left_arm", limits=False)
    P, Q = K.joint_positions(sym, x), K.joint_positions(sym, y)
    for j in mirror.limb_joints(sym, "left_arm"):
        reflected = S0 @ (P[j] - x[:3]) + x[:3]
        assert np.linalg.norm(Q[m[j]] - reflected) < 1e-3


def test_names_mirror_both_ways(ch):
    from core.body.skeleton import LANDMARKS

    for n in list(LANDMARKS) + ch.names + ["lradius.end", "head.mid"]:
        other = mirror.mirror_body_point(ch, n)
        assert mirror.mirror_body_point(ch, other) == n
        ch.body_point(other)  # it exists
    assert mirror.mirror_body_point(ch, "left_wrist") == "right_wrist"
    assert mirror.mirror_body_point(ch, "lowerback") == "lowerback"
    p = mirror.mirror_body_point(ch, {"joint": "lradius", "offset": [0.1, 0.2, 0.3]})
    assert p == {"joint": "rradius", "offset": [-0.1, 0.2, 0.3]}
    assert {mirror.mirror_landmark(n) for n in PHOTO_JOINTS} == set(PHOTO_JOINTS)
    assert mirror.limb_of(ch, "ltibia") == "left_leg" and mirror.limb_of(ch, "thorax") is None
    with pytest.raises(KeyError, match="unknown limb"):
        mirror.limb_joints(ch, "tail")


def test_mirror_poses_mirrors_each_row(ch, poses):
    X = poses[:20]
    M = mirror.mirror_poses(ch, X)
    assert M.shape == X.shape
    for x, m in zip(X, M, strict=True):
        assert np.array_equal(m, mirror.mirror_pose(ch, x))
    assert not np.allclose(M, X)
    assert mirror.mirror_poses(ch, X[:0]).shape == (0, X.shape[1])
