"""Forward kinematics and analytic Jacobians of the shipped character."""

from __future__ import annotations

import numpy as np
import pytest
from numeric import central_difference

from core.body import kinematics as K
from core.body.skeleton import LANDMARKS


def random_pose(ch, rng, wide: bool = False) -> np.ndarray:
    x = np.zeros(ch.n_pose)
    x[:3] = rng.normal(0, 1, 3)
    x[3:6] = rng.normal(0, 1.2, 3)
    if wide:  # beyond the limits too: the Jacobian must hold everywhere
        x[6:] = rng.uniform(-2.5, 2.5, ch.n_coords)
    else:
        x[6:] = rng.uniform(ch.lower, ch.upper)
    return x


def numeric_jacobian(ch, x, pts, h=1e-6):
    return central_difference(lambda y: K.point_positions(ch, y, pts), x, h)


def all_points(ch):
    names = list(ch.named_points())
    offsets = [("lradius", (0.03, -0.02, 0.05)), ("head", (0.0, 0.1, 0.08)), ("root", (0.1, 0, 0))]
    return K.compile_points(ch, names + offsets)


@pytest.mark.parametrize("wide", [False, True])
def test_jacobian_matches_central_differences(ch, wide):
    rng = np.random.default_rng(1 if wide else 0)
    pts = all_points(ch)
    for _ in range(40):
        x = random_pose(ch, rng, wide)
        P, J = K.point_jacobian(ch, x, pts)
        Jn = numeric_jacobian(ch, x, pts)
        assert np.abs(J - Jn).max() <= 1e-6 * np.abs(Jn).max()
        np.testing.assert_allclose(P, K.point_positions(ch, x, pts), atol=1e-12)


def test_jacobian_at_zero_angles_and_rest(ch):
    """Rotation vectors of length 0 are the Rodrigues edge case."""
    pts = all_points(ch)
    for x in (np.zeros(ch.n_pose), ch.rest_pose()):
        _, J = K.point_jacobian(ch, x, pts)
        Jn = numeric_jacobian(ch, x, pts)
        assert np.abs(J - Jn).max() <= 1e-6 * np.abs(Jn).max()


def test_compiled_kernels_match_numpy_reference(ch):
    rng = np.random.default_rng(2)
    pts = all_points(ch)
    X = np.array([random_pose(ch, rng, wide=True) for _ in range(25)])
    PB = K.forward_batch(ch, X)
    PW, WW = K.forward_batch_with_rotations(ch, X)
    for i, x in enumerate(X):
        ref = K.forward(ch, x)
        np.testing.assert_allclose(PB[i], ref.positions, atol=1e-12)
        np.testing.assert_allclose(PW[i], ref.positions, atol=1e-12)
        np.testing.assert_allclose(WW[i], ref.rotations, atol=1e-12)
        P, W = K.world_transforms(ch, x)
        np.testing.assert_allclose(P, ref.positions, atol=1e-12)
        np.testing.assert_allclose(W, ref.rotations, atol=1e-12)
        P1, J1 = K.point_jacobian(ch, x, pts)
        P2, J2 = K.point_jacobian_reference(ch, x, pts)
        np.testing.assert_allclose(J1, J2, atol=1e-12)
        np.testing.assert_allclose(P1, P2, atol=1e-12)


def test_world_rotations_are_rotations(ch):
    rng = np.random.default_rng(3)
    _, W = K.forward_batch_with_rotations(ch, np.array([random_pose(ch, rng) for _ in range(10)]))
    eye = np.broadcast_to(np.eye(3), W.shape)
    np.testing.assert_allclose(W @ np.swapaxes(W, -1, -2), eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(W), 1.0, atol=1e-12)


def test_bone_lengths_preserved(ch):
    """FK moves bones rigidly: every joint keeps its distance to its parent."""
    rng = np.random.default_rng(4)
    X = np.array([random_pose(ch, rng, wide=True) for _ in range(50)])
    P = K.forward_batch(ch, X)
    par = ch.parents
    rest = np.array([np.linalg.norm(j.offset) for j in ch.joints])
    d = np.linalg.norm(P[:, 1:] - P[:, par[1:]], axis=-1)
    np.testing.assert_allclose(d, np.broadcast_to(rest[1:], d.shape), atol=1e-12)


def test_root_translation_moves_everything(ch):
    x = ch.rest_pose()
    P0 = K.joint_positions(ch, x)
    x[:3] += (0.5, -0.25, 2.0)
    np.testing.assert_allclose(K.joint_positions(ch, x) - P0, np.tile((0.5, -0.25, 2.0), (31, 1)))


def test_hinge_moves_only_descendants(ch):
    x = ch.rest_pose()
    P0 = K.joint_positions(ch, x)
    x[6 + ch.coords_of("ltibia").start] = 1.0  # bend the left knee
    P1 = K.joint_positions(ch, x)
    moved = np.linalg.norm(P1 - P0, axis=1) > 1e-9
    assert {ch.names[j] for j in np.flatnonzero(moved)} == {"lfoot", "ltoes"}
    # the knee bends backwards: the ankle goes behind (-z) the knee
    assert P1[ch.joint_index("lfoot"), 2] < P1[ch.joint_index("ltibia"), 2] - 0.1


def test_body_points(ch):
    pts = ch.named_points()
    assert set(LANDMARKS) <= set(pts)
    for jt in ch.joints:
        assert jt.name in pts
        if np.linalg.norm(jt.bone) > 0:
            np.testing.assert_allclose(
                pts[f"{jt.name}.mid"].offset * 2, pts[f"{jt.name}.end"].offset
            )
    bp = ch.body_point(("lradius", (0.01, 0.02, 0.03)))
    assert bp.joint == ch.joint_index("lradius")
    with pytest.raises(KeyError, match="unknown joint"):
        ch.body_point("nosuchbone")
    with pytest.raises(KeyError):
        ch.body_point(("lradius", (0.0, float("nan"), 0.0)))
    with pytest.raises(KeyError, match="place on a bone"):
        ch.body_point("lradius.somewhere")


def test_bone_end_point_equals_child_joint(ch):
    rng = np.random.default_rng(5)
    x = random_pose(ch, rng)
    P = K.joint_positions(ch, x)
    pts = K.compile_points(ch, ["ltibia.end", "lhumerus.end", "lowerback.end"])
    ends = K.point_positions(ch, x, pts)
    for k, child in enumerate(["lfoot", "lradius", "upperback"]):
        np.testing.assert_allclose(ends[k], P[ch.joint_index(child)], atol=1e-12)


def test_wrong_pose_length_is_rejected(ch):
    with pytest.raises(ValueError, match="6 \\+ D"):
        K.joint_positions(ch, np.zeros(ch.n_pose - 1))
    with pytest.raises(ValueError):
        K.forward_batch(ch, np.zeros((3, ch.n_pose + 2)))
