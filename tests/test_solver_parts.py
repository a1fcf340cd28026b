"""The solver's pieces on their own: one term builder per constraint type, the one
photo-camera rule, the bounded LM loop, and the run context a search passes along."""

from __future__ import annotations

import numpy as np
import pytest

from core.body import kinematics as K
from core.body.skeleton import LIMBS
from core.geometry.camera import PinholeCamera
from core.solve.constraints import (
    TYPES,
    ConstraintSet,
    Direction3D,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Orientation3D,
    Point2D,
    Point3D,
)
from core.solve.lm import Damping, free_variables, minimise
from core.solve.options import SolveOptions
from core.solve.problem import Problem
from core.solve.run import RunContext
from core.solve.scene import photo_camera
from core.solve.solver import Solver
from core.solve.starts import depth_flip_targets
from core.solve.terms import TERM_BUILDERS, builder_class


def camera(side: bool = False) -> PinholeCamera:
    """A camera 3.75 m in front of the figure, or (``side``) to its left."""
    if not side:
        return PinholeCamera(1280, 960, 1600.0, R=np.diag([1.0, -1.0, -1.0]), t=[0, 0.9, 3.75])
    R = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
    return PinholeCamera(1280, 960, 1600.0, R=R, t=[0, 0.9, 3.75])


def test_every_constraint_type_has_a_term_builder():
    assert set(TYPES.values()) <= set(TERM_BUILDERS)

    class Pin(Point3D):  # a subclass nobody registered: its base's builder
        pass

    assert builder_class(Pin()) is Point3D and builder_class(Fixed()) is Fixed


def test_one_term_per_class_and_camera_in_first_use_order(ch):
    cs = ConstraintSet(ch, cameras={"photo": camera(), "side": camera(side=True)})
    cs.add(Point2D(point="head", target=(600, 200), camera="photo"))
    cs.add(Point3D(point="left_wrist", target=(0.3, 1.0, 0.0)))
    cs.add(Point2D(point="neck", target=(600, 260), camera="side"))
    cs.add(Fixed(point="right_ankle", target=(0.1, 0.05, 0.0)))
    cs.add(Point2D(point="pelvis", target=(600, 500), camera="photo"))
    cs.add(Distance3D(a="left_wrist", b="right_wrist", distance=0.5))
    cs.add(Distance2D(a="left_ankle", b="right_ankle", distance=80.0, camera="photo"))
    cs.add(Orientation2D(a="left_elbow", b="left_wrist", direction=(0.0, 1.0), camera="photo"))
    cs.add(Direction3D(a="right_elbow", b="right_wrist", direction=(0, 0, 1), camera="side"))
    cs.add(Orientation3D(joint="lhumerus"))
    cs.add(Orientation3D(joint="rhumerus", enabled=False))
    pb = Problem.compile(ch, cs.enabled(), cs.cameras)
    kinds = [t.kind for t in pb.terms]
    assert kinds == [
        "point2d",
        "point3d",
        "point2d",
        "fixed",
        "distance3d",
        "distance2d",
        "orientation2d",
        "direction3d",
        "orientation3d",
    ]
    c = list(cs)
    assert pb.terms[0].ids == [c[0].id, c[4].id] and pb.terms[0].cam is cs.cameras["photo"]
    assert pb.terms[2].ids == [c[2].id] and pb.terms[2].cam is cs.cameras["side"]
    assert pb.terms[4].cam is None and pb.terms[5].cam is cs.cameras["photo"]
    # the rows: 2 per 2D point, 3 per 3D point, 1 per distance or direction, 9 per frame
    assert pb.n_rows == 3 * 2 + 2 * 3 + 4 * 1 + 9
    r, J = pb.residuals(ch.neutral_pose())
    assert r.shape == (pb.n_rows,) and J.shape == (pb.n_rows, ch.n_pose)


def test_the_photo_camera_is_the_one_most_screen_constraints_use(ch):
    cams = {"a": camera(), "b": camera(side=True)}
    a, b = (Point2D(point="head", target=(1, 2), camera=n) for n in "ab")
    b2 = Point2D(point="neck", target=(1, 2), camera="b")
    p3 = Point3D(point="head", target=(0, 1, 0))
    assert photo_camera([p3], cams) is None
    assert photo_camera([a, b, b2, p3], cams) is cams["b"]
    assert photo_camera([a, b], cams) is cams["a"]  # a tie: the first used
    assert photo_camera([a, b, b2], cams, sole=True) is None
    assert photo_camera([b, b2, p3], cams, sole=True) is cams["b"]
    # the depth flips mirror the limbs along that camera's axis
    cs = ConstraintSet(ch, cameras=cams)
    cs.extend([a, b, b2])
    x = ch.neutral_pose()
    x[6:] = np.clip(0.4, ch.lower, ch.upper)  # limbs out of the image plane
    P = K.joint_positions(ch, x)
    flips = dict(depth_flip_targets(ch, cs, x))
    limb, (j0, j1, _) = next((k, v) for k, v in LIMBS.items() if f"flip-{k}-upper" in flips)
    bone = P[ch.joint_index(j1)] - P[ch.joint_index(j0)]
    moved = flips[f"flip-{limb}-upper"][j1] - P[ch.joint_index(j0)]

    def mirrored(view):
        return bone - 2 * (bone @ view) * view

    assert np.allclose(moved, mirrored(cams["b"].R[2]))
    assert not np.allclose(moved, mirrored(cams["a"].R[2]))


class Quadratic:
    """``|y - c|^2`` with the LM objective's interface."""

    def __init__(self, c):
        self.c = np.asarray(c, float)

    def value(self, y):
        return float((y - self.c) @ (y - self.c))

    def derivatives(self, y):
        return self.value(y), 2.0 * (y - self.c), 2.0 * np.eye(len(y))


def test_the_lm_loop_finds_a_bounded_minimum():
    bounds = (np.array([-1.0, -1.0]), np.array([1.0, 0.5]))
    out = minimise(
        Quadratic([0.3, 2.0]),
        np.array([5.0, -5.0]),  # outside: projected first
        bounds,
        max_iterations=50,
        tol_energy=1e-12,
        tol_step=1e-12,
        limit=float("inf"),
        warn=pytest.fail,
    )
    assert out.converged and np.allclose(out.y, [0.3, 0.5])
    # held at the bound it presses against, free along the other
    assert list(free_variables(out.y, np.array([-1.0, -3.0]), bounds)) == [True, False]
    d = Damping()
    d.after_rejection()
    d.after_rejection()
    assert (d.lam, d.nu) == (1e-4 * 2 * 4, 8.0)
    d.after_gain(1.0)  # a perfect prediction shrinks the damping threefold
    assert np.isclose(d.lam, 8e-4 / 3) and d.nu == 2.0


def test_the_run_context_is_passed_on_not_kept(ch):
    ctx = RunContext.start(SolveOptions(max_iterations=100, tol_energy=1e-9))
    capped = ctx.capped(5, has_density=True)
    assert (capped.max_iterations, capped.tol_energy) == (5, SolveOptions().search_tol_energy)
    assert ctx.searching(has_density=False) is ctx  # no density: the options' own rule
    later = ctx.until(ctx.deadline - 1.0)
    capped.warn("one")
    later.warn("one")
    later.warn("two")
    assert ctx.warnings == ["one", "two"]  # one list for the whole solve, each once
    # a solve leaves nothing of itself on the solver
    cs = ConstraintSet(ch, cameras={"photo": camera()})
    for n, t in (("head", (640, 200)), ("pelvis", (640, 480)), ("left_ankle", (600, 800))):
        cs.add(Point2D(point=n, target=t, camera="photo"))
    solver = Solver(ch)
    before = dict(vars(solver))
    solver.solve(cs, hypotheses=2)
    assert dict(vars(solver)) == before
