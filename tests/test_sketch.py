"""Sketches -> constraints (core.solve.sketch) and the sketch evaluation's strokes (core.evaluation.sketch).

Ground-truth poses are samples of the shipped prior placed in front of a random photo
camera; no raw data is needed.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from core.body import kinematics as K
from core.body.skeleton import LIMBS, default_character
from core.errors import SketchError
from core.evaluation.evaluate import random_camera
from core.evaluation.sketch import StrokeNoise, hint_pose, synth_limb_stroke, synth_spine_stroke
from core.solve.constraints import ConstraintSet, Orientation2D, Point2D
from core.solve.sketch import (
    LIMB_ALGORITHM,
    SPINE_JOINTS,
    add_limb_sketch,
    add_spine_sketch,
    get_sketch,
    infer_limb,
    rederive_sketches,
    remove_sketch,
    sketch_constraints,
    spine_bone_lengths,
)
from core.solve.solver import Solver


def _pose(ch, prior, seed: int) -> np.ndarray:
    q = np.clip(prior.sample(1, random_state=seed)[0][: ch.n_coords], ch.lower, ch.upper)
    x = np.zeros(ch.n_pose)
    x[1] = ch.rest_height()
    x[4] = np.random.default_rng(seed).uniform(-0.6, 0.6)  # turn a little
    x[6:] = q
    return x


def _bent_pose(ch, prior, limb: str, min_bend: float = 35.0, max_bend: float = 140.0):
    """A prior sample whose limb projects with a clear bend, its camera and the 2D joints."""
    a, b, c = LIMBS[limb]
    for seed in range(200):
        x = _pose(ch, prior, seed)
        cam = random_camera(np.random.default_rng(seed), x, ch)
        uv = _proj(ch, cam, x, (a, b, c))
        u, v = uv[1] - uv[0], uv[2] - uv[1]
        if min(np.linalg.norm(u), np.linalg.norm(v)) < 40:
            continue
        bend = _angle(u, v)
        if min_bend < bend < max_bend:
            return x, cam, uv
    raise AssertionError("no suitable test pose")  # pragma: no cover


def _proj(ch, cam, x, names):
    P = K.joint_positions(ch, x)
    return cam.project(P[[ch.joint_index(n) for n in names]])


def _angle(u, v) -> float:
    u = np.asarray(u, float) / np.linalg.norm(u)
    v = np.asarray(v, float) / np.linalg.norm(v)
    return math.degrees(math.acos(float(np.clip(u @ v, -1, 1))))


def _polyline(nodes, n_per=60, jitter=0.4, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = [nodes[0]]
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        t = np.linspace(0, 1, n_per + 1)[1:, None]
        pts.extend(a + t * (b - a))
    P = np.array(pts)
    return P + rng.normal(scale=jitter, size=P.shape)


def _cset(ch, cam) -> ConstraintSet:
    return ConstraintSet(ch, cameras={"photo": cam})


# --- limb sketches ------------------------------------------------------------------------


@pytest.mark.parametrize("limb", list(LIMBS))
def test_limb_sketch_makes_two_orientations_and_a_joint(ch, prior, limb):
    x, cam, uv = _bent_pose(ch, prior, limb)
    cs = _cset(ch, cam)
    events = []
    cs.changed.connect(lambda e, i: events.append((e, i)))
    sid = add_limb_sketch(cs, _polyline(uv), limb=limb, x=x)
    cons = sketch_constraints(cs, sid)
    assert len(cs) == 3 and len(cons) == 3
    assert all(c.source == sid for c in cons)
    by_id = {c.id: c for c in cons}
    a, b, c = LIMBS[limb]
    up, lo, jt = by_id[f"{sid}.upper"], by_id[f"{sid}.lower"], by_id[f"{sid}.joint"]
    assert isinstance(up, Orientation2D) and (up.a, up.b) == (a, b)
    assert isinstance(lo, Orientation2D) and (lo.a, lo.b) == (b, c)
    assert isinstance(jt, Point2D) and jt.point == b and jt.camera == "photo"
    assert _angle(up.direction, uv[1] - uv[0]) < 2.0
    assert _angle(lo.direction, uv[2] - uv[1]) < 2.0
    assert np.linalg.norm(np.asarray(jt.target) - uv[1]) < 3.0
    rec = get_sketch(cs, sid)
    assert rec["kind"] == "limb" and rec["limb"] == limb and rec["camera"] == "photo"
    assert rec["algorithm"] == LIMB_ALGORITHM and rec["limb_inferred"] is False
    assert sorted(rec["constraints"]) == sorted(by_id)
    assert rec["sigma_px"] == jt.sigma and rec["sigma_dir"] == up.sigma
    assert np.allclose(rec["stroke"], _polyline(uv))
    assert [e for e, _ in events] == ["added"] * 3 + ["sketch"]
    assert events[-1] == ("sketch", sid)


def test_straight_stroke_gives_orientations_only(ch, prior):
    x = _pose(ch, prior, 3)
    cam = random_camera(np.random.default_rng(3), x, ch)
    root = _proj(ch, cam, x, ["lhumerus"])[0]
    d = np.array([0.6, 0.8])
    stroke = _polyline([root, root + 150 * d], n_per=120)
    cs = _cset(ch, cam)
    sid = add_limb_sketch(cs, stroke, limb="left_arm", x=x)
    cons = sketch_constraints(cs, sid)
    assert len(cons) == 2 and all(isinstance(c, Orientation2D) for c in cons)
    for c in cons:
        assert _angle(c.direction, d) < 1.0
    assert get_sketch(cs, sid)["derived"]["straight"] is True


def test_reversed_stroke_is_oriented_by_the_limb_root(ch, prior):
    x, cam, uv = _bent_pose(ch, prior, "right_leg")
    fwd = _polyline(uv)
    cs = _cset(ch, cam)
    s1 = add_limb_sketch(cs, fwd, limb="right_leg", x=x)
    s2 = add_limb_sketch(cs, fwd[::-1], limb="right_leg", x=x)
    for role in ("upper", "lower"):
        assert _angle(cs[f"{s1}.{role}"].direction, cs[f"{s2}.{role}"].direction) < 1.0
    assert np.linalg.norm(cs[f"{s1}.joint"].target - cs[f"{s2}.joint"].target) < 1.0
    assert get_sketch(cs, s2)["derived"]["reversed"] is True
    assert _angle(cs[f"{s2}.upper"].direction, uv[1] - uv[0]) < 2.0
    # Without a pose the drawing order is kept: drawn tip -> root, read as root -> tip.
    s3 = add_limb_sketch(cs, fwd[::-1], limb="right_leg")
    assert _angle(cs[f"{s3}.upper"].direction, uv[1] - uv[2]) < 2.0
    assert get_sketch(cs, s3)["root_hint"] is None


@pytest.mark.parametrize("limb", list(LIMBS))
@pytest.mark.parametrize("backwards", [False, True])
def test_limb_inference_picks_the_drawn_limb(ch, prior, limb, backwards):
    x, cam, uv = _bent_pose(ch, prior, limb)
    stroke = _polyline(uv)[:: -1 if backwards else 1]
    assert infer_limb(ch, cam, stroke, x) == limb
    cs = _cset(ch, cam)
    sid = add_limb_sketch(cs, stroke, x=x)
    rec = get_sketch(cs, sid)
    assert rec["limb"] == limb and rec["limb_inferred"] is True
    assert _angle(cs[f"{sid}.upper"].direction, uv[1] - uv[0]) < 2.0


def test_noisy_strokes_recover_joints_and_directions(ch, prior):
    """Hand-like strokes (core.evaluation.sketch's noise) over many projected limbs."""
    rng = np.random.default_rng(7)
    joint_err, dir_err = [], []
    for seed in range(25):
        x = _pose(ch, prior, 100 + seed)
        cam = random_camera(np.random.default_rng(seed), x, ch)
        cs = _cset(ch, cam)
        for limb, chain in LIMBS.items():
            uv = _proj(ch, cam, x, chain)
            if (
                _angle(uv[1] - uv[0], uv[2] - uv[1]) < 30
                or min(np.linalg.norm(uv[1] - uv[0]), np.linalg.norm(uv[2] - uv[1])) < 30
            ):
                continue
            sid = add_limb_sketch(cs, synth_limb_stroke(rng, *uv), limb=limb, x=x)
            d = get_sketch(cs, sid)["derived"]
            dir_err += [
                _angle(d["directions"][0], uv[1] - uv[0]),
                _angle(d["directions"][1], uv[2] - uv[1]),
            ]
            if not d["straight"]:
                joint_err.append(float(np.linalg.norm(np.array(d["joint"]) - uv[1])))
    assert len(dir_err) >= 40
    assert np.median(dir_err) < 4.0 and np.percentile(dir_err, 90) < 12.0
    assert len(joint_err) >= 0.8 * len(dir_err) / 2
    assert np.median(joint_err) < 6.0


def test_end_points_option_pins_root_and_tip(ch, prior):
    x, cam, uv = _bent_pose(ch, prior, "left_arm")
    cs = _cset(ch, cam)
    stroke = _polyline(uv)[::-1]
    sid = add_limb_sketch(cs, stroke, limb="left_arm", x=x, end_sigma_px=6.0)
    a, b, c = LIMBS["left_arm"]
    root, tip = cs[f"{sid}.root"], cs[f"{sid}.tip"]
    assert (root.point, tip.point) == (a, c) and root.sigma == tip.sigma == 6.0
    assert np.linalg.norm(root.target - uv[0]) < 3.0
    assert np.linalg.norm(tip.target - uv[2]) < 3.0
    assert len(sketch_constraints(cs, sid)) == 5
    assert get_sketch(cs, sid)["end_sigma_px"] == 6.0
    # A hook at the tip end moves the stroke's last point sideways, not the target.
    u = (uv[2] - uv[1]) / np.linalg.norm(uv[2] - uv[1])
    hooked = np.vstack([_polyline(uv), uv[2] + 8.0 * np.array([[-u[1], u[0]]])])
    s2 = add_limb_sketch(cs, hooked, limb="left_arm", x=x, end_sigma_px=6.0)
    assert np.linalg.norm(cs[f"{s2}.tip"].target - uv[2]) < 4.0
    # The default is the paper's: no end constraints.
    s3 = add_limb_sketch(cs, stroke, limb="left_arm", x=x)
    assert f"{s3}.tip" not in cs and "end_sigma_px" not in get_sketch(cs, s3)
    with pytest.raises(SketchError, match="end_sigma_px"):
        add_limb_sketch(cs, stroke, limb="left_arm", x=x, end_sigma_px=0.0)


def test_constraint_id_clash_rolls_back(ch, prior):
    x, cam, uv = _bent_pose(ch, prior, "left_arm")
    cs = _cset(ch, cam)
    cs.add(Point2D(point="head", target=(1.0, 2.0), camera="photo", id="S.joint"))
    before = cs.to_dict()
    with pytest.raises(SketchError, match="S.joint"):
        add_limb_sketch(cs, _polyline(uv), limb="left_arm", x=x, sketch_id="S")
    assert cs.to_dict() == before
    sid = add_limb_sketch(cs, _polyline(uv), limb="left_arm", x=x)
    assert sid != "S" and len(cs) == 4


# --- spine sketches -----------------------------------------------------------------------


def test_spine_joints_are_distinct_and_ordered(ch):
    L = spine_bone_lengths(ch)
    assert L.shape == (3,) and np.all(L > 0.05)
    idx = [ch.joint_index(j) for j in SPINE_JOINTS]
    assert idx[0] == 0 and all(ch.joints[i].parent >= 0 for i in idx[1:])


@pytest.mark.parametrize("backwards", [False, True])
def test_spine_sketch_places_points_by_length_ratios(ch, prior, backwards):
    x = _pose(ch, prior, 5)
    cam = random_camera(np.random.default_rng(5), x, ch)
    a, b = _proj(ch, cam, x, ["root", "lowerneck"])
    curve = _polyline([a, b], n_per=300, jitter=0.2)[:: -1 if backwards else 1]
    cs = _cset(ch, cam)
    sid = add_spine_sketch(cs, curve, x=x, sigma_px=3.0)
    cons = sketch_constraints(cs, sid)
    assert [c.point for c in cons] == list(SPINE_JOINTS)
    assert all(isinstance(c, Point2D) and c.sigma == 3.0 and c.source == sid for c in cons)
    L = spine_bone_lengths(ch)
    frac = np.concatenate([[0], np.cumsum(L)]) / L.sum()
    expect = a + frac[:, None] * (b - a)
    got = np.array([c.target for c in cons])
    assert np.abs(got - expect).max() < 2.0
    rec = get_sketch(cs, sid)
    assert rec["kind"] == "spine" and len(rec["constraints"]) == 4


# --- remove, round trip, re-derive ------------------------------------------------------------


def _sketched_set(ch, prior):
    x, cam, uv = _bent_pose(ch, prior, "left_arm")
    cs = _cset(ch, cam)
    cs.add(Point2D(point="head", target=(300.0, 100.0), camera="photo"))
    s_arm = add_limb_sketch(cs, _polyline(uv), limb="left_arm", x=x)
    sp = _proj(ch, cam, x, SPINE_JOINTS)
    s_sp = add_spine_sketch(cs, _polyline(list(sp)), x=x)
    return cs, x, cam, uv, s_arm, s_sp


def test_remove_sketch_removes_everything_it_made(ch, prior):
    x, cam, uv = _bent_pose(ch, prior, "left_leg")
    cs = _cset(ch, cam)
    cs.add(Point2D(point="head", target=(300.0, 100.0), camera="photo"))
    before = cs.to_dict()
    sid = add_limb_sketch(cs, _polyline(uv), limb="left_leg", x=x)
    assert len(cs) == 4 and len(cs.sketches) == 1
    events = []
    cs.changed.connect(lambda e, i: events.append((e, i)))
    rec = remove_sketch(cs, sid)
    assert rec["id"] == sid
    assert cs.to_dict() == before
    assert [e for e, _ in events] == ["removed"] * 3 + ["sketch"]
    with pytest.raises(SketchError, match="no sketch"):
        remove_sketch(cs, sid)


def test_remove_sketch_after_its_constraint_was_deleted(ch, prior):
    cs, *_, s_arm, s_sp = _sketched_set(ch, prior)
    cs.remove(f"{s_arm}.joint")
    remove_sketch(cs, s_arm)
    assert not any(c.source == s_arm for c in cs)
    assert [r["id"] for r in cs.sketches] == [s_sp]


def test_json_round_trip_keeps_sketches_and_constraints(ch, prior, tmp_path):
    cs, x, cam, uv, s_arm, s_sp = _sketched_set(ch, prior)
    d = cs.to_dict()
    text = json.dumps(d)
    cs2 = ConstraintSet.from_dict(json.loads(text), ch)
    assert cs2.to_dict() == d
    f = tmp_path / "c.json"
    cs.save(f)
    cs3 = ConstraintSet.load(f, ch)
    assert cs3.to_dict() == d
    # Re-deriving the loaded sketches gives the same constraints.
    assert sorted(rederive_sketches(cs3, force=True)) == sorted([s_arm, s_sp])
    c_old = {c["id"]: c for c in d["constraints"]}
    for c in cs3.to_dict()["constraints"]:
        o = c_old[c["id"]]
        for k in ("target", "direction"):
            if k in c:
                assert np.allclose(c[k], o[k], atol=1e-9)
    # New sketches on a loaded set get fresh ids.
    s_new = add_limb_sketch(cs3, _polyline(uv), limb="left_arm", x=x)
    assert s_new not in (s_arm, s_sp)
    remove_sketch(cs3, s_arm)
    assert not any(c.source == s_arm for c in cs3)


def test_rederive_updates_old_algorithms_and_keeps_user_settings(ch, prior):
    cs, *_, s_arm, s_sp = _sketched_set(ch, prior)
    assert rederive_sketches(cs) == []  # everything current
    get_sketch(cs, s_arm)["algorithm"] = "limb/0"
    cs.update(f"{s_arm}.joint", sigma=9.0, enabled=False)
    cs.update(f"{s_arm}.upper", direction=(1.0, 0.0))  # stale derived value
    assert rederive_sketches(cs) == [s_arm]
    assert get_sketch(cs, s_arm)["algorithm"] == LIMB_ALGORITHM
    j = cs[f"{s_arm}.joint"]
    assert j.sigma == 9.0 and j.enabled is False
    assert not np.allclose(cs[f"{s_arm}.upper"].direction, (1.0, 0.0))
    # A broken record raises and changes nothing.
    before = cs.to_dict()
    get_sketch(cs, s_sp)["stroke"] = [[1.0, 1.0]]
    snapshot = cs.to_dict()
    with pytest.raises(SketchError, match=r"sketches\[1\].*single point"):
        rederive_sketches(cs, force=True)
    assert cs.to_dict() == snapshot != before


# --- solving ------------------------------------------------------------------------------


def _dist_to_polyline(pts: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    out = []
    for p in pts:
        t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
        out.append(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
    return np.array(out)


def _limb_samples(ch, cam, x, limb, n=20) -> np.ndarray:
    uv = _proj(ch, cam, x, LIMBS[limb])
    t = np.linspace(0, 1, n)[:, None]
    return np.vstack([uv[0] + t * (uv[1] - uv[0]), uv[1] + t * (uv[2] - uv[1])])


def test_solving_moves_the_sketched_limb_onto_the_stroke(ch, prior):
    x_true, cam, uv = _bent_pose(ch, prior, "right_arm")
    x0 = hint_pose(ch, x_true)  # arms down: far from the sketched arm
    stroke = _polyline(uv)
    cs = _cset(ch, cam)
    add_spine_sketch(cs, _polyline(list(_proj(ch, cam, x_true, SPINE_JOINTS))), x=x0)
    add_limb_sketch(cs, stroke, limb="right_arm", x=x0)
    before = _dist_to_polyline(_limb_samples(ch, cam, x0, "right_arm"), stroke).mean()
    res = Solver(ch, prior).solve(cs, x0=x0)
    after = _dist_to_polyline(_limb_samples(ch, cam, res.x, "right_arm"), stroke).mean()
    assert before > 10.0
    assert after < 0.3 * before and after < 8.0


def test_cli_solves_a_constraint_file_with_sketches(ch, prior, tmp_path, capsys):
    from core.cli.main import main

    cs, *_ = _sketched_set(ch, prior)
    f = tmp_path / "sketch.json"
    cs.save(f)
    out = tmp_path / "out.json"
    assert main(["solve", str(f), "--json", str(out), "-o", str(tmp_path / "p.bvh")]) == 0
    res = json.loads(out.read_text())
    assert len(res["pose"]) == ch.n_pose and res["energies"]["orientation2d"] >= 0
    assert (tmp_path / "p.bvh").stat().st_size > 0
    # The file is still a valid set with its sketches after the solve.
    assert ConstraintSet.load(f, ch).sketches == cs.sketches


# --- bad strokes change nothing -------------------------------------------------------------

BAD_LIMB = {
    "empty": dict(stroke=[]),
    "single point": dict(stroke=[[10.0, 10.0]]),
    "all points equal": dict(stroke=[[10.0, 10.0]] * 5),
    "tiny scribble": dict(stroke=[[300.0, 200.0], [301.5, 201.0], [300.5, 202.0], [302.0, 200.5]]),
    "NaN": dict(stroke=[[0.0, 0.0], [float("nan"), 5.0], [50.0, 50.0]]),
    "infinite": dict(stroke=[[0.0, 0.0], [float("inf"), 5.0], [50.0, 50.0]]),
    "wrong shape": dict(stroke=[[0.0, 0.0, 1.0], [5.0, 5.0, 1.0]]),
    "not numbers": dict(stroke=[["a", "b"], ["c", "d"]]),
    "unknown camera": dict(camera="side"),
    "unknown limb": dict(limb="tail"),
    "no limb and no pose": dict(limb=None, x=None),
    "far from every limb": dict(stroke=[[5000.0, 5000.0], [5200.0, 5100.0]], limb=None),
    "bad sigma": dict(sigma_px=-1.0),
    "NaN sigma": dict(sigma_dir=float("nan")),
    "bad pose": dict(x=np.zeros(5)),
    "duplicate sketch id": dict(sketch_id="DUP"),
}


@pytest.mark.parametrize("case", list(BAD_LIMB))
def test_bad_limb_sketch_raises_and_changes_nothing(ch, prior, case):
    x, cam, uv = _bent_pose(ch, prior, "left_arm")
    cs = _cset(ch, cam)
    add_limb_sketch(cs, _polyline(uv), limb="left_arm", x=x, sketch_id="DUP")
    args = dict(stroke=_polyline(uv), camera="photo", limb="left_arm", x=x)
    args.update(BAD_LIMB[case])
    before = cs.to_dict()
    version = cs.version
    events = []
    cs.changed.connect(lambda e, i: events.append(e))
    with pytest.raises(SketchError) as exc:
        add_limb_sketch(cs, args.pop("stroke"), **args)
    assert str(exc.value)
    assert cs.to_dict() == before and cs.version == version and events == []


@pytest.mark.parametrize(
    "case",
    [
        dict(curve=[]),
        dict(curve=[[1.0, 2.0]]),
        dict(curve=[[3.0, 3.0], [3.0, 3.0]]),
        dict(curve=[[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]]),
        dict(curve=[[0.0, 0.0], [np.nan, 1.0], [20.0, 40.0]]),
        dict(camera="nope"),
        dict(sigma_px=0.0),
    ],
)
def test_bad_spine_sketch_raises_and_changes_nothing(ch, prior, case):
    x = _pose(ch, prior, 1)
    cam = random_camera(np.random.default_rng(1), x, ch)
    cs = _cset(ch, cam)
    good = _polyline(list(_proj(ch, cam, x, SPINE_JOINTS)))
    add_spine_sketch(cs, good, x=x)
    args = dict(curve=good, camera="photo", x=x)
    args.update(case)
    before = cs.to_dict()
    with pytest.raises(SketchError):
        add_spine_sketch(cs, args.pop("curve"), **args)
    assert cs.to_dict() == before


def test_error_messages_name_the_problem(ch, prior):
    x, cam, uv = _bent_pose(ch, prior, "left_arm")
    cs = _cset(ch, cam)
    with pytest.raises(SketchError, match="unknown camera 'side'.*photo"):
        add_limb_sketch(cs, _polyline(uv), camera="side", limb="left_arm")
    with pytest.raises(SketchError, match="unknown limb 'tail'"):
        add_limb_sketch(cs, _polyline(uv), limb="tail")
    with pytest.raises(SketchError, match="far from every limb"):
        add_limb_sketch(cs, [[5000.0, 5000.0], [5200.0, 5100.0]], x=x)
    with pytest.raises(SketchError, match="point 1 is NaN"):
        add_limb_sketch(cs, [[0, 0], [np.nan, 0], [9, 9]], limb="left_arm")
    with pytest.raises(SketchError, match="too small"):
        add_limb_sketch(cs, [[0, 0], [1, 1], [2, 0]], limb="left_arm")


# --- the evaluation's synthetic strokes ----------------------------------------------------------


def test_synthetic_strokes_look_hand_drawn():
    rng = np.random.default_rng(0)
    root, mid, tip = np.array([100.0, 100.0]), np.array([200.0, 150.0]), np.array([220.0, 260.0])
    ns, flipped = [], 0
    for _ in range(60):
        s = synth_limb_stroke(rng, root, mid, tip)
        ns.append(len(s))
        assert np.all(np.isfinite(s))
        flipped += np.linalg.norm(s[0] - tip) < np.linalg.norm(s[0] - root)
        assert min(np.linalg.norm(s[[0, -1]] - root, axis=1)) < 25
    assert min(ns) >= 30 and max(ns) <= 3000 and max(ns) > 10 * min(ns)
    assert 10 < flipped < 50
    c = synth_spine_stroke(
        rng, np.array([[0.0, 0.0], [0, 50], [5, 100], [0, 150]]), StrokeNoise(jitter_px=(0.5, 0.5))
    )
    assert 30 <= len(c) <= 3000


def test_run_sketch_eval_on_a_tiny_database(ch, prior):
    """The evaluation end to end on prior samples posing as held-out subjects."""
    from core.data.dataset import TEST_SUBJECTS, PoseDatabase
    from core.evaluation.sketch import run_sketch_eval

    n = 4
    Q = np.clip(prior.sample(n, random_state=3)[:, : ch.n_coords], ch.lower, ch.upper)
    root = np.zeros((n, 6))
    root[:, 1] = ch.rest_height()
    db = PoseDatabase(
        Q,
        root,
        np.array([0, 0, 1, 1]),
        np.arange(n),
        np.array(["a", "b"]),
        np.array(["01", TEST_SUBJECTS[0]]),
        np.array(["amc", "amc"]),
        np.array([30.0, 30.0]),
        30.0,
        np.array(ch.coord_names),
    )
    out = run_sketch_eval(ch, db, prior, n_test=2, seed=0, max_seconds=0.5, max_iterations=100)
    methods = {"MFA", "IK", "MFA_flips"}
    assert set(out["sketch_ideal"]) == methods and set(out["sketch_with_ends_ideal"]) == methods
    assert "sketch" not in out  # no subject skeletons: no honest case
    assert out["config"]["n_test"] == 2 and out["config"]["test_subjects"] == [TEST_SUBJECTS[0]]
    assert out["details"]["ideal"]["limb_strokes"] == 8
    for v in ("sketch_ideal", "sketch_with_ends_ideal"):
        assert all(math.isfinite(e) and e >= 0 for e in out[v].values())
    assert out["orientation_deg_median"] < 10.0
    json.dumps(out)
    # the honest case: the subject's own skeleton (longer arms), the default camera
    from dataclasses import replace

    joints = [
        replace(j, bone=j.bone * (1.1 if j.name[1:] == "humerus" else 1.0)) for j in ch.joints
    ]
    by = {j.name: j for j in joints}
    joints = [
        replace(j, offset=by[ch.joints[j.parent].name].bone.copy()) if j.parent >= 0 else j
        for j in joints
    ]
    sub = type(ch)(joints, ch.lower, ch.upper, {})
    out = run_sketch_eval(
        ch, db, prior, n_test=2, seed=0, max_seconds=0.5, max_iterations=100,
        skeletons={TEST_SUBJECTS[0]: sub},
    )  # fmt: skip
    for v in ("sketch", "sketch_with_ends"):
        assert set(out[v]) == methods and all(e > 0 for e in out[v].values())
    assert out["config"]["honest_subjects"] == [TEST_SUBJECTS[0]]
    assert 0 < out["sketch_floor_cm"] < min(out["sketch"].values())
    assert out["details"]["honest"]["limb_strokes"] == 8


def test_example_command_names_a_missing_database(tmp_path, capsys):
    from core.cli.main import main

    assert main(["example", "sketch", "-o", str(tmp_path / "s.txt"), "--data", "/nonexistent"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_an_arm_drawn_from_a_hand_on_the_hip_is_an_arm():
    """Hand on the hip, stroke drawn hand -> elbow -> shoulder (overshooting the
    shoulder): its start is nearer the hip than its end is to the shoulder, but a leg
    does not run up the torso."""
    from core.geometry.camera import PinholeCamera
    from core.solve.sketch import infer_limb

    ch = default_character()
    x = ch.neutral_pose()
    x[1] = 0.95
    cam = PinholeCamera.for_image(1280, 960, target=(0.0, 0.9, 0.0))
    J = K.joint_positions(ch, x)
    sh, hip = cam.project(J[[ch.joint_index("lhumerus"), ch.joint_index("lfemur")]])
    hand = hip + np.array([6.0, 0.0])
    up = (sh - hip) / np.linalg.norm(sh - hip)
    elbow = 0.5 * (hand + sh) + 60.0 * np.array([up[1], -up[0]]) * np.sign(hip[0] - 640 + 1e-9)
    end = sh + 15.0 * (sh - elbow) / np.linalg.norm(sh - elbow)
    stroke = np.vstack([np.linspace(hand, elbow, 30), np.linspace(elbow, end, 30)[1:]])
    assert infer_limb(ch, cam, stroke, x) == "left_arm"
    # and a real leg stroke from the same hip, heading down, stays a leg
    knee, ankle = cam.project(J[[ch.joint_index("ltibia"), ch.joint_index("lfoot")]])
    leg = np.vstack([np.linspace(hip, knee, 30), np.linspace(knee, ankle, 30)[1:]])
    assert infer_limb(ch, cam, leg, x) == "left_leg"


@pytest.mark.parametrize("limb", [[], {}, 3, None, "left_tail"])
def test_a_sketch_record_with_a_nonsense_limb_is_refused_naming_the_field(ch, limb):
    from core.solve.sketch import checked_records

    cset = ConstraintSet(ch)
    rec = {
        "id": "s1",
        "kind": "limb",
        "camera": "photo",
        "limb": limb,
        "stroke": [[0.0, 0.0], [10.0, 10.0]],
        "sigma_px": 4.0,
        "sigma_dir": 0.004,
    }
    with pytest.raises(SketchError, match="limb"):
        checked_records([rec], cset)
