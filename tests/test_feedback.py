"""core.solve.feedback: each constraint's residual in its own unit, its ratio to its sigma
as the solver sees it, names a person reads, and constraints that can never be met."""

from __future__ import annotations

import numpy as np
import pytest

from core.annotate.posing import NEXT_LANDMARK, Posing
from core.errors import ConstraintError
from core.solve import feedback as F
from core.solve.constraints import Distance3D, Orientation2D, Point2D


@pytest.fixture
def posing(ch, prior):
    """Every kind of constraint, and two sketches."""
    p = Posing.for_image(ch, prior, 960, 1280)
    px = p.landmark_pixels()
    for n in ("head", "left_wrist", "right_knee", "pelvis"):
        p.set_point2d(n, px[n] + [12.0, 5.0])
    p.pin("left_toe")
    p.add_distance2d("left_wrist", "right_wrist", 150.0)
    p.add_distance3d("left_ankle", "right_ankle", 0.5)
    p.add_point3d("right_hand", p.landmark_position("right_hand") + [0.05, 0.0, 0.0])
    p.add_direction("left_elbow", (0, 0), (1, 1))
    arm = [
        px["right_shoulder"] + (px["right_wrist"] - px["right_shoulder"]) * t / 20
        for t in range(21)
    ]
    p.sketch_limb([tuple(q) for q in arm], "right_arm")
    spine = [px["pelvis"] + (px["neck_base"] - px["pelvis"]) * t / 20 for t in range(21)]
    p.sketch_spine([tuple(q + [3 * np.sin(k / 3), 0]) for k, q in enumerate(spine)])
    return p


def test_names_a_person_reads(ch, posing):
    names = [r.name for r in F.residuals(ch, posing.cset, posing.x)]
    for expected in (
        "left wrist → photo point",
        "pin: left toe",
        "distance: left wrist – right wrist",
        "3D distance: left ankle – right ankle",
        "right hand → 3D point",
        "left forearm direction",
        "right upper arm direction",  # the limb sketch's bones
        "right forearm direction",
        "right shoulder → stroke end",
        "pelvis → spine curve",
    ):
        assert expected in names, (expected, names)
    assert F.point_name(ch, "ltibia") == "left knee"  # a CMU joint, by its landmark
    assert F.point_name(ch, "lradius.end") == "near left wrist"
    assert F.bone_name(ch, "right_hip", "right_knee") == "right thigh"
    assert F.sketch_name(posing.cset.sketches[0]) == "sketch: right arm"


def test_residuals_in_their_own_units(ch, posing):
    p = posing
    by = {r.name: r for r in F.residuals(ch, p.cset, p.x)}
    px = p.landmark_pixels()
    c = next(c for c in p.cset if isinstance(c, Point2D) and c.point == "left_wrist")
    r = by["left wrist → photo point"]
    assert r.unit == "px" and r.value == pytest.approx(np.linalg.norm(px["left_wrist"] - c.target))
    assert r.ratio == pytest.approx(r.value / c.sigma_value)
    d = by["3D distance: left ankle – right ankle"]
    gap = np.linalg.norm(p.landmark_position("left_ankle") - p.landmark_position("right_ankle"))
    assert d.unit == "cm" and d.value == pytest.approx(100 * abs(gap - 0.5))
    o = by["left forearm direction"]
    v = px["left_wrist"] - px["left_elbow"]
    angle = np.degrees(np.arccos(v @ [1, 1] / np.linalg.norm(v) / np.sqrt(2)))
    assert o.unit == "°" and o.value == pytest.approx(angle)
    assert (
        by["pin: left toe"].unit == "cm" and by["distance: left wrist – right wrist"].unit == "px"
    )
    assert {r.sketch for r in by.values()} == {None} | {k["id"] for k in p.cset.sketches}


def test_ratios_are_the_solvers_own_residuals(ch, posing):
    """ratio = |the solver's weighted residual| for every constraint, so ratio**2 is the
    constraint's share of the energy."""
    assert F.check_against_solver(ch, posing.cset, posing.x) < 1e-9
    res = F.residuals(ch, posing.cset, posing.x)
    _, terms = posing.solver.energy(posing.cset, posing.x)
    for kind in {r.kind for r in res}:
        assert sum(r.ratio**2 for r in res if r.kind == kind) == pytest.approx(terms[kind])


def test_levels_by_sigma(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    uv = p.landmark_pixels()["head"]
    cid = p.cset.add(Point2D(point="head", target=tuple(uv + [0.0, 1.0]), camera="photo"))
    p.cset.add(
        Point2D(point="neck", target=tuple(p.landmark_pixels()["neck"] + [5.0, 0]), camera="photo")
    )
    p.cset.add(
        Point2D(
            point="pelvis", target=tuple(p.landmark_pixels()["pelvis"] + [40.0, 0]), camera="photo"
        )
    )
    levels = [r.level for r in F.residuals(ch, p.cset, p.x)]
    assert levels == ["ok", "warn", "bad"]  # 0.5, 2.5 and 20 sigma
    p.cset.update(cid, enabled=False)
    assert F.residuals(ch, p.cset, p.x)[0].level == "off"


def test_a_direction_on_a_rigid_bone_is_refused_with_the_reason(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    with pytest.raises(ConstraintError, match="left hand cannot turn on its own"):
        p.add_direction("left_wrist", (0, 0), (1, 0))
    assert len(p.cset) == 0 and not p.can_undo()  # refused: nothing changed
    refused = [a for a in NEXT_LANDMARK if F.never_met(ch, Orientation2D(a=a, b=NEXT_LANDMARK[a]))]
    assert sorted(refused) == ["left_wrist", "right_wrist"]  # every other bone can turn
    assert "elbow" in F.never_met(ch, Orientation2D(a="rhand", b="rhand.end"))
    assert F.never_met(ch, Distance3D(a="left_wrist", b="right_wrist", distance=0.3)) is None


def test_sigmas_in_the_users_units(ch):
    o = Orientation2D(a="left_elbow", b="left_wrist", sigma=0.002)
    assert F.sigma_in_units(o) == pytest.approx(3.62, abs=0.01)  # degrees
    assert F.sigma_from_units(o, F.sigma_in_units(o)) == pytest.approx(0.002)
    d = Distance3D(a="left_wrist", b="right_wrist", sigma=0.01)
    assert F.sigma_in_units(d) == pytest.approx(1.0)  # cm
    assert F.sigma_from_units(d, 2.0) == pytest.approx(0.02)


def test_feedback_follows_a_drag(ch, prior):
    """The cache of compiled points survives the target moving (every mouse move)
    and follows a structural change."""
    p = Posing.for_image(ch, prior, 960, 1280)
    fb = F.Feedback(ch)
    p.begin_drag("left_wrist")
    start = p.landmark_pixels()["left_wrist"]
    for k in range(5):
        p.drag_to(start + [0.0, -20.0 * k])
        (r,) = fb.residuals(p.cset, p.x)
        c = next(iter(p.cset))
        assert r.value == pytest.approx(
            np.linalg.norm(p.landmark_pixels()["left_wrist"] - c.target)
        )
    p.end_drag()
    p.pin("pelvis")
    assert [r.name for r in fb.residuals(p.cset, p.x)] == [
        "left wrist → photo point",
        "pin: pelvis",
    ]
