"""The orientation3d constraint (a joint turned by hand): residual, analytic Jacobian
against finite differences, energy in radians, JSON round trip, validation, solving."""

from __future__ import annotations

import json

import numeric
import numpy as np
import pytest

from core.body import kinematics as K
from core.errors import ConstraintError
from core.geometry.rotations import rotvec_to_matrix
from core.solve.constraints import ConstraintSet, Orientation3D, Point3D, constraint_from_dict
from core.solve.problem import Problem
from core.solve.solver import Solver

#: a ball joint, a hinge, a saddle, the root, the spine, the head, and a landmark
JOINTS = ("lhumerus", "rtibia", "lfoot", "root", "thorax", "head", "left_elbow")


def random_pose(ch, rng):
    return numeric.random_pose(ch, rng, lean=0.5, spread=1.0)


def random_rotation(rng):
    return rotvec_to_matrix(rng.normal(0, 1.0, 3))


def test_jacobian_matches_finite_differences(ch):
    rng = np.random.default_rng(0)
    cs = ConstraintSet(ch)
    cs.extend(Orientation3D(joint=j, rotation=random_rotation(rng), sigma=0.05) for j in JOINTS)
    pb = Problem.compile(ch, cs.enabled(), cs.cameras)
    assert pb.n_rows == 9 * len(JOINTS)
    for _ in range(10):
        x = random_pose(ch, rng)
        r, J = pb.residuals(x)
        Jn = numeric.central_difference(lambda y: pb.residuals(y, jac=False)[0], x)
        assert np.abs(J - Jn).max() <= 1e-5 * max(1.0, np.abs(Jn).max())
        # a coordinate of a joint that does not move the frame has a zero column
        assert np.all(J[:9, 6:][:, ch.coords_of("rtibia")] == 0.0)


def test_energy_is_the_angle_over_sigma_squared(ch):
    """|W - R|_F^2 / (2 s^2) = 2 (1 - cos a) / s^2, about (a / s)^2 for small a."""
    rng = np.random.default_rng(1)
    x = random_pose(ch, rng)
    _, W = K.world_transforms(ch, x)
    j = ch.joint_index("lhumerus")
    for angle in (0.0, 0.01, 0.3, 2.0):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = rotvec_to_matrix(axis * angle) @ W[j]
        cs = ConstraintSet(ch)
        cs.add(Orientation3D(joint="lhumerus", rotation=R, sigma=0.05))
        e = Problem.compile(ch, cs.enabled(), cs.cameras).energies(x)["orientation3d"]
        assert e == pytest.approx(2 * (1 - np.cos(angle)) / 0.05**2, abs=1e-9)
        if angle <= 0.01:
            assert e == pytest.approx((angle / 0.05) ** 2, rel=1e-4, abs=1e-12)


def test_json_round_trip_and_landmark_joint(ch, tmp_path):
    rng = np.random.default_rng(2)
    cs = ConstraintSet(ch)
    R = random_rotation(rng)
    cid = cs.add(Orientation3D(joint="left_elbow", rotation=R, sigma=0.03))
    cs.save(tmp_path / "c.json")
    back = ConstraintSet.load(tmp_path / "c.json", ch)
    c = back[cid]
    assert isinstance(c, Orientation3D) and c.joint == "left_elbow" and c.sigma == 0.03
    assert np.abs(np.asarray(c.rotation) - R).max() < 1e-12
    assert c.joint_index(ch) == ch.joint_index("lradius")
    assert back.to_dict() == cs.to_dict()  # idempotent: a second round trip changes nothing
    d = json.loads((tmp_path / "c.json").read_text())["constraints"][0]
    assert d["type"] == "orientation3d" and np.array(d["rotation"]).shape == (3, 3)
    # a matrix rounded in JSON (6 digits) is made orthonormal again on load
    d["rotation"] = np.round(np.array(d["rotation"]), 6).tolist()
    c = constraint_from_dict(d)
    c.validate(ch, {})
    M = np.asarray(c.rotation)
    assert np.abs(M @ M.T - np.eye(3)).max() < 1e-12


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"joint": "lhand"}, r"field 'joint'.*'lhand' is rigid"),
        ({"joint": "nosuchjoint"}, r"field 'joint'.*nosuchjoint"),
        ({"joint": {"joint": "lradius", "offset": [0, 0, 0]}}, r"field 'joint': expected a joint"),
        ({"rotation": [[1, 0, 0], [0, 1, 0]]}, r"field 'rotation': expected 3 rows of 3"),
        ({"rotation": [1, 0, 0, 0, 1]}, r"field 'rotation': expected 9 numbers"),
        ({"rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"field 'rotation': not a rotation"),
        ({"rotation": [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"field 'rotation': not a rotation"),
        ({"rotation": [[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"field 'rotation': must be finite"),
        ({"sigma": 0}, r"field 'sigma'"),
    ],
)
def test_bad_orientations_name_the_constraint_and_field(ch, fields, match):
    d = {"type": "orientation3d", "id": "turn-1", "joint": "lhumerus"}
    d["rotation"] = np.eye(3).tolist()
    d.update(fields)
    cs = ConstraintSet(ch)
    with pytest.raises(ConstraintError, match=f"orientation3d turn-1.*{match}"):
        cs.add(constraint_from_dict(d))
    assert len(cs) == 0
    with pytest.raises(ConstraintError, match="unknown field"):
        constraint_from_dict({**d, "rotation": np.eye(3).tolist(), "angle": 3})


def test_the_solver_meets_orientations(ch):
    """IK with the orientations of a pose's moving joints and its pelvis position finds
    that pose's joint frames, from a start far from it."""
    rng = np.random.default_rng(3)
    x = ch.neutral_pose()
    x[6:] = np.clip(rng.normal(0, 0.3, ch.n_coords), ch.lower, ch.upper)
    _, W = K.world_transforms(ch, x)
    cs = ConstraintSet(ch)
    for name in ("root", "lhumerus", "lradius", "rfemur", "rtibia", "rfoot", "thorax"):
        cs.add(Orientation3D(joint=name, rotation=W[ch.joint_index(name)], sigma=0.01))
    cs.add(Point3D(point="pelvis", target=x[:3], sigma=0.01))
    start = ch.neutral_pose()
    res = Solver(ch, None).solve(cs, x0=start)
    _, W1 = K.world_transforms(ch, res.x)
    for name in ("lhumerus", "lradius", "rtibia", "rfoot"):
        j = ch.joint_index(name)
        angle = np.arccos(np.clip((np.trace(W1[j].T @ W[j]) - 1) / 2, -1, 1))
        assert np.degrees(angle) < 0.1, name
    assert res.energies["orientation3d"] < 1e-6


def test_fit_proportions_leave_an_orientation_unchanged(ch):
    """With the figure's bone scales as variables (Fit proportions), a bone's length
    scales the points on it; the orientation term reads only directions, so its
    residual does not depend on the scales and its Jacobian still matches."""
    from core.body.proportions import Proportions, scale_fit

    rng = np.random.default_rng(4)
    cs = ConstraintSet(ch)
    cs.extend(Orientation3D(joint=j, rotation=random_rotation(rng), sigma=0.05) for j in JOINTS)
    pb = Problem.compile(ch, cs.enabled(), cs.cameras)
    fit = scale_fit(ch, Proportions.from_preset("child", fit=True))
    x = random_pose(ch, rng)
    z = fit.z0 + rng.normal(0, 0.1, fit.n)
    r, J = pb.residuals(x, True, fit, z)
    assert J.shape == (9 * len(JOINTS), ch.n_pose + fit.n)
    assert np.abs(r - pb.residuals(x, jac=False)[0]).max() < 1e-12  # scales change nothing
    assert np.abs(J[:, ch.n_pose :]).max() < 1e-9
    cols = range(0, ch.n_pose, 5)
    fd = numeric.central_difference(lambda y: pb.residuals(y, False, fit, z)[0], x, columns=cols)
    for k, i in enumerate(cols):
        assert np.abs(J[:, i] - fd[:, k]).max() <= 1e-5 * max(1.0, np.abs(fd[:, k]).max())
