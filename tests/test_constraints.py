"""Constraint residuals and analytic Jacobians, the constraint set, its JSON and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numeric import central_difference, random_pose

from core.body import kinematics as K
from core.body.skeleton import default_character
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.solve.constraints import (
    ConstraintSet,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Point2D,
    Point3D,
    constraint_from_dict,
)
from core.solve.problem import Problem


@pytest.fixture()
def cam():
    return PinholeCamera.for_image(1280, 960, target=(0.0, 0.9, 0.0))


def every_type(cam_name="photo"):
    off = {"joint": "lradius", "offset": [0.02, -0.01, 0.04]}
    return [
        Point2D(point="left_wrist", target=(700.0, 400.0), camera=cam_name, sigma=2.0),
        Point2D(point=off, target=(650.0, 380.0), camera=cam_name, sigma=3.0),
        Point3D(point="right_ankle", target=(0.1, 0.05, 0.2), sigma=0.02),
        Fixed(point="head.mid", target=(0.0, 1.6, 0.05), sigma=0.01),
        Distance3D(a="left_hand", b="right_hand", distance=0.3, sigma=0.01),
        Distance2D(a="left_knee", b="right_knee", distance=80.0, camera=cam_name, sigma=2.0),
        Orientation2D(
            a="rradius", b="rradius.end", direction=(0.3, 1.0), camera=cam_name, sigma=0.01
        ),
        Orientation2D(a="lfemur", b="ltibia", direction=(-1.0, 0.2), camera=cam_name, sigma=0.02),
    ]


def test_every_type_jacobian_matches_finite_differences(ch, cam):
    rng = np.random.default_rng(0)
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cs.extend(every_type())
    pb = Problem.compile(ch, cs.enabled(), cs.cameras)
    assert pb.n_rows == 2 + 2 + 3 + 3 + 1 + 1 + 1 + 1
    for _ in range(15):
        x = random_pose(ch, rng)
        r, J = pb.residuals(x)
        Jn = central_difference(lambda y: pb.residuals(y, jac=False)[0], x)
        assert np.abs(J - Jn).max() <= 1e-5 * max(1.0, np.abs(Jn).max())


def test_residuals_are_the_documented_energies(ch, cam):
    rng = np.random.default_rng(1)
    x = random_pose(ch, rng)
    cs = ConstraintSet(ch, cameras={"photo": cam})
    c2 = Point2D(point="left_wrist", target=(700.0, 400.0), camera="photo", sigma=2.5)
    c3 = Point3D(point="right_ankle", target=(0.1, 0.05, 0.2), sigma=0.02)
    d3 = Distance3D(a="left_hand", b="right_hand", distance=0.3, sigma=0.01)
    o2 = Orientation2D(
        a="rradius", b="rradius.end", direction=(0.6, 0.8), camera="photo", sigma=0.05
    )
    cs.extend([c2, c3, d3, o2])
    pts = K.compile_points(
        ch, ["left_wrist", "right_ankle", "left_hand", "right_hand", "rradius", "rradius.end"]
    )
    P = K.point_positions(ch, x, pts)
    e = Problem.compile(ch, cs.enabled(), cs.cameras).energies(x)
    assert e["point2d"] == pytest.approx(np.sum((cam.project(P[0]) - c2.target) ** 2) / 2.5**2)
    assert e["point3d"] == pytest.approx(np.sum((P[1] - c3.target) ** 2) / 0.02**2)
    assert e["distance3d"] == pytest.approx(
        (np.linalg.norm(P[2] - P[3]) - 0.3) ** 2 / 0.01**2, rel=1e-9
    )
    v = cam.project(P[5]) - cam.project(P[4])
    u = v / np.linalg.norm(v)
    assert e["orientation2d"] == pytest.approx((1 - u @ np.array([0.6, 0.8])) ** 2 / 0.05**2)


def test_set_emits_changes_and_version(ch, cam):
    cs = ConstraintSet(ch, cameras={"photo": cam})
    events = []
    cs.changed.connect(lambda ev, cid: events.append((ev, cid)))
    cid = cs.add(Point2D(point="head", target=(640, 200), camera="photo"))
    v = cs.version
    cs.update(cid, target=(650, 210))
    cs.update(cid, sigma=5.0)
    assert cs[cid].sigma == 5.0 and list(cs[cid].target) == [650, 210]
    cs.remove(cid)
    assert [e for e, _ in events] == ["added", "updated", "updated", "removed"]
    assert cs.version == v + 3 and len(cs) == 0


def test_bad_update_leaves_the_constraint_untouched(ch, cam):
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cid = cs.add(Point2D(point="head", target=(640, 200), camera="photo"))
    before = cs.to_dict()
    for bad in (
        {"sigma": 0.0},
        {"sigma": -1},
        {"target": (np.nan, 1.0)},
        {"target": (1, 2, 3)},
        {"point": "nosuchjoint"},
        {"camera": "other"},
        {"colour": "red"},
    ):
        with pytest.raises(ConstraintError):
            cs.update(cid, **bad)
    assert cs.to_dict() == before


@pytest.mark.parametrize(
    "c, match",
    [
        (Point3D(point="head", target=(np.inf, 0, 0)), "target.*finite"),
        (Point3D(point="head", target=(0, 0)), "expected 3 numbers"),
        (Point3D(point="lbanana", target=(0, 0, 0)), "unknown joint 'lbanana'"),
        (Point3D(point="head.nose", target=(0, 0, 0)), "place on a bone"),
        (Point3D(point="head", target=(0, 0, 0), sigma=-0.1), "sigma.*positive"),
        (Distance3D(a="head", b="pelvis", distance=-1.0), "distance.*>= 0"),
        (Point2D(point="head", target=(1, 2), camera="nope"), "unknown camera 'nope'"),
        (Orientation2D(a="head", b="head.end", direction=(0, 0), camera="photo"), "zero"),
    ],
)
def test_bad_constraints_name_the_constraint_and_field(ch, cam, c, match):
    cs = ConstraintSet(ch, cameras={"photo": cam})
    with pytest.raises(ConstraintError, match=match) as info:
        cs.add(c)
    assert c.id in str(info.value)
    assert len(cs) == 0


def test_extend_is_atomic(ch, cam):
    cs = ConstraintSet(ch, cameras={"photo": cam})
    good = Point3D(point="head", target=(0, 1.6, 0))
    bad = Point3D(point="head", target=(0, np.nan, 0))
    with pytest.raises(ConstraintError):
        cs.extend([good, bad])
    assert len(cs) == 0


def test_json_round_trip(ch, cam, tmp_path):
    cs = ConstraintSet(ch, cameras={"photo": cam}, prior_weight=0.7)
    cs.extend(every_type())
    f = tmp_path / "c.json"
    cs.save(f)
    back = ConstraintSet.load(f, ch)
    assert back.to_dict() == cs.to_dict()
    x = random_pose(ch, np.random.default_rng(3))
    e1 = Problem.compile(ch, cs.enabled(), cs.cameras).energies(x)
    e2 = Problem.compile(ch, back.enabled(), back.cameras).energies(x)
    assert e1 == pytest.approx(e2)


def test_bone_shorthand_for_orientation(ch):
    c = constraint_from_dict(
        {"type": "orientation2d", "bone": "lradius", "direction": [0, 1], "camera": "photo"}
    )
    assert c.a == "lradius" and c.b == "lradius.end"


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.update(version=99), "version"),
        (lambda d: d.update(format="other"), "format"),
        (lambda d: d.update(extra=1), "unknown field"),
        (
            lambda d: d["constraints"].append({"type": "laser"}),
            r"constraints\[\d+\].*unknown constraint type",
        ),
        (lambda d: d["constraints"][0].update(sigma="big"), r"constraints\[0\].*sigma"),
        (lambda d: d["constraints"][0].update(wobble=2), r"constraints\[0\].*unknown field"),
        (lambda d: d["cameras"]["photo"].update(fx=-5), "cameras.photo"),
        (lambda d: d.update(constraints={}), "must be a list"),
    ],
)
def test_bad_json_names_the_field(ch, cam, tmp_path, mutate, match):
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cs.extend(every_type())
    d = json.loads(json.dumps(cs.to_dict()))
    mutate(d)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(d))
    with pytest.raises(ConstraintError, match=match):
        ConstraintSet.load(f, ch)


def test_unreadable_json_names_file_and_line(ch, tmp_path):
    f = tmp_path / "broken.json"
    f.write_text('{\n "format": "posetrace-constraints",\n "version": 1,\n oops\n}')
    with pytest.raises(ConstraintError, match=r"broken\.json:4"):
        ConstraintSet.load(f, ch)
    with pytest.raises(ConstraintError, match="cannot read"):
        ConstraintSet.load(tmp_path / "missing.json", ch)


def test_fixed_captures_the_current_position(ch):
    x = random_pose(ch, np.random.default_rng(5))
    cs = ConstraintSet(ch)
    cid = cs.add_fixed("left_knee", x)
    p = K.point_positions(ch, x, K.compile_points(ch, ["left_knee"]))[0]
    np.testing.assert_allclose(cs[cid].target, p)
    assert Problem.compile(ch, cs.enabled(), cs.cameras).energies(x)["fixed"] == pytest.approx(0)


def test_remove_source_removes_what_a_sketch_produced(ch, cam):
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cs.extend(
        [
            Point2D(point="left_elbow", target=(1, 2), camera="photo", source="sketch-1"),
            Orientation2D(
                a="lhumerus", b="lradius", direction=(1, 0), camera="photo", source="sketch-1"
            ),
            Point2D(point="head", target=(3, 4), camera="photo"),
        ]
    )
    gone = cs.remove_source("sketch-1")
    assert len(gone) == 2 and [c.point for c in cs] == ["head"]


def test_new_constraints_after_loading_a_saved_set_get_fresh_ids(ch, tmp_path):
    cs = ConstraintSet(ch)
    for k in range(5):
        cs.add(Point3D(point="head", target=(0, 1.6 + k, 0)))
    f = tmp_path / "s.json"
    cs.save(f)
    back = ConstraintSet.load(f, ch)
    for k in range(20):  # what a new process would create next
        back.add(Point3D(point="pelvis", target=(0, 0.9, k)))
    assert len(back) == 25 and len({c.id for c in back}) == 25


def test_sigma_is_stored_as_a_float_and_targets_are_copies():
    ch = default_character()
    cs = ConstraintSet(ch)
    arr = np.array([0.0, 1.0, 0.0])
    cid = cs.add(Point3D(point="head", target=arr, sigma="0.5"))
    arr[0] = 5.0  # the caller's array is not the constraint's
    assert cs[cid].target[0] == 0.0
    assert isinstance(cs[cid].sigma, float) and cs[cid].sigma == 0.5
    cs.update(cid, sigma=np.float32(0.25))
    assert type(cs[cid].sigma) is float
    json.dumps(cs.to_dict())  # saveable
    with pytest.raises(ConstraintError, match="field 'sigma'"):
        cs.update(cid, sigma="abc")


def test_replace_source_keeps_the_users_clicks_and_unique_ids(ch, cam):
    """A detector's or an import's constraints replace the earlier ones of their sources;
    a body point the user clicked keeps the user's click, also against a point that
    stands for it; ids the user's constraints (or each other) use get a ``'``."""
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cs.add(Point2D(id="k1", point="left_wrist", target=(10.0, 10.0), camera="photo"))  # the user's
    cs.add(Point2D(id="old", point="left_knee", target=(5.0, 5.0), source="det", camera="photo"))
    new = [
        Point2D(id="k1", point="right_wrist", target=(20.0, 20.0), source="det", camera="photo"),
        Point2D(id="k2", point="left_wrist", target=(11.0, 11.0), source="det", camera="photo"),
        Point2D(id="nose", point="right_ankle", target=(30.0, 30.0), source="det", camera="photo"),
        Point2D(id="k3", point="left_ankle", target=(40.0, 40.0), source="det", camera="photo"),
        Point2D(id="k3", point="right_knee", target=(41.0, 41.0), source="det", camera="photo"),
    ]
    stands = {"nose": "left_wrist"}  # as a detector's nose stands for the head
    added = cs.replace_source(("det",), new, stands_for=lambda c: stands.get(c.id))
    assert "old" not in cs  # the earlier detector constraint is gone
    assert [c.point for c in added] == ["right_wrist", "left_ankle", "right_knee"]
    assert [c.id for c in added] == ["k1'", "k3", "k3'"]
    assert cs["k1"].point == "left_wrist" and cs["k1"].source is None  # the user's stays
    assert len({c.id for c in cs}) == len(cs)


def test_a_copy_is_independent_and_has_no_listeners(ch):
    cs = ConstraintSet(ch, cameras={"photo": PinholeCamera.for_image(640, 480)})
    cid = cs.add(Point2D(point="head", target=(320, 100), camera="photo", sigma=2.0))
    heard = []
    cs.changed.connect(lambda *a: heard.append(a))
    other = cs.copy()
    assert other.to_dict() == cs.to_dict()
    other.update(cid, sigma=4.0, target=(1.0, 2.0))
    other.set_camera("photo", PinholeCamera.for_image(800, 600))
    assert cs[cid].sigma == 2.0 and tuple(cs[cid].target) == (320.0, 100.0)
    assert cs.cameras["photo"].width == 640 and heard == []


def test_a_click_without_a_sigma_keeps_the_default_through_files_and_edits(ch):
    from core.solve.constraints import DEFAULT_SIGMA

    cs = ConstraintSet(ch, cameras={"photo": PinholeCamera.for_image(640, 480)})
    auto = cs.add(Point2D(point="head", target=(320, 100), camera="photo"))
    own = cs.add(Point2D(point="neck", target=(320, 140), camera="photo", sigma=2.0))
    assert cs[auto].default_sigma and cs[auto].sigma is None
    assert cs[auto].sigma_value == DEFAULT_SIGMA["point2d"] == cs[own].sigma_value
    assert not cs[own].default_sigma  # the user's 2 px is the user's, not the default
    d = cs.to_dict()
    by = {c["id"]: c for c in d["constraints"]}
    assert "sigma" not in by[auto] and by[own]["sigma"] == 2.0
    back = ConstraintSet.from_dict(json.loads(json.dumps(d)), ch)
    assert back[auto].default_sigma and not back[own].default_sigma
    cs.update(auto, sigma=5.0)
    assert cs[auto].sigma == 5.0 and not cs[auto].default_sigma
    cs.update(auto, sigma=None)
    assert cs[auto].default_sigma
    # the other kinds still take their default as their own value
    assert Point3D(point="head", target=(0, 1.6, 0)).sigma == DEFAULT_SIGMA["point3d"]
    with pytest.raises(ConstraintError, match="field 'sigma'"):
        cs.update(own, sigma=-1.0)
