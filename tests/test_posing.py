"""core.annotate.posing: every action of the window as a plain call (no Qt)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.annotate.anchor import ANCHOR_FADE_PX
from core.annotate.background import drag_solve, search
from core.annotate.changes import Change
from core.annotate.hypotheses import ADOPT_RELATIVE_GAIN, SHOWN_MINIMUM_M
from core.annotate.joints import below
from core.annotate.posing import PHOTO, Posing, default_camera, pose_distance
from core.body.skeleton import PHOTO_JOINTS
from core.errors import ConstraintError
from core.prior.sample import sample_poses
from core.solve.constraints import DEFAULT_SIGMA


@pytest.fixture
def posing(ch, prior):
    return Posing.for_image(ch, prior, 960, 1280)


def _truth(ch, prior, posing, seed=3):
    """A natural pose standing where the default camera looks, and its clicks."""
    x = sample_poses(prior, ch, 1, random_state=seed).X[0].copy()
    x[[0, 2]] = posing.standing_pose()[[0, 2]]
    return x, posing.landmark_pixels(x)


def test_default_camera_frames_the_standing_figure(ch, posing):
    uv = np.array(list(posing.landmark_pixels().values()))
    cam = posing.camera
    assert cam == default_camera(ch, 960, 1280)
    assert cam.focal == pytest.approx(np.hypot(960, 1280))
    assert uv[:, 1].min() > 0.05 * cam.height and uv[:, 1].max() < 0.95 * cam.height
    assert abs(uv[:, 0].mean() - cam.width / 2) < 0.1 * cam.width


def test_drag_moves_the_point_and_is_one_undo_step(posing):
    events = []
    posing.changed.connect(events.append)
    start = posing.landmark_pixels()["left_wrist"].copy()
    posing.begin_drag("left_wrist")
    for k in range(1, 8):
        posing.drag_to(start + [0, -20.0 * k])
    posing.end_drag()
    assert np.linalg.norm(posing.landmark_pixels()["left_wrist"] - (start + [0, -140])) < 1.0
    assert len(posing.cset) == 1 and Change.POSE in events and Change.CONSTRAINTS in events
    assert posing.undo_label() == "drag left wrist"
    assert posing.undo() and len(posing.cset) == 0
    assert np.linalg.norm(posing.landmark_pixels()["left_wrist"] - start) < 1e-6
    assert posing.redo() and len(posing.cset) == 1
    assert not posing.can_redo()


def test_drag_without_begin_is_an_error(posing):
    with pytest.raises(ConstraintError, match="begin_drag"):
        posing.drag_to((1.0, 2.0))
    with pytest.raises(ConstraintError, match="unknown body point"):
        posing.begin_drag("left_tail")


def test_clicks_of_a_real_pose_are_matched(ch, prior, posing):
    x, px = _truth(ch, prior, posing)
    for name in PHOTO_JOINTS:
        posing.set_point2d(name, px[name])
    got = posing.landmark_pixels()
    err = max(np.linalg.norm(got[n] - px[n]) for n in PHOTO_JOINTS)
    assert err < 3.0, err
    assert posing.result is not None
    assert posing.determined()


def test_every_constraint_type_is_one_call(ch, posing):
    a = posing.set_point2d("head", (480.0, 200.0))
    assert posing.set_point2d("head", (485.0, 205.0)) == a  # moves, does not add
    posing.add_distance2d("left_wrist", "right_wrist", 150.0)
    posing.add_distance3d("left_ankle", "right_ankle")  # as it is now
    posing.add_direction("left_elbow", (0, 0), (0, 10))
    fixed = posing.pin("right_ankle")
    knee = posing.landmark_position("left_knee") + [0.05, 0.03, 0.0]
    posing.add_point3d("left_knee", knee)
    kinds = sorted(c.kind for c in posing.cset)
    assert kinds == ["distance2d", "distance3d", "fixed", "orientation2d", "point2d", "point3d"]
    pinned = posing.cset[fixed].target
    assert np.linalg.norm(posing.landmark_position("right_ankle") - pinned) < 0.02
    assert np.linalg.norm(posing.landmark_position("left_knee") - knee) < 0.02
    wrist = posing.landmark_pixels()
    assert abs(np.linalg.norm(wrist["left_wrist"] - wrist["right_wrist"]) - 150.0) < 3.0
    with pytest.raises(ConstraintError, match="starts no bone"):
        posing.add_direction("head_top", (0, 0), (1, 0))


def test_a_refused_edit_changes_nothing(posing):
    cid = posing.set_point2d("head", (480.0, 200.0))
    before = json.dumps(posing.cset.to_dict())
    x = posing.x.copy()
    n_undo = len(posing.history)
    with pytest.raises(ConstraintError, match="sigma"):
        posing.set_sigma(cid, -1.0)
    with pytest.raises(ConstraintError):
        posing.set_point2d("head", (np.nan, 1.0))
    with pytest.raises(ConstraintError):
        posing.add_distance2d("left_wrist", "nowhere", 10.0)
    with pytest.raises(ConstraintError):
        posing.set_prior_weight(-2)
    assert json.dumps(posing.cset.to_dict()) == before
    assert np.array_equal(posing.x, x) and len(posing.history) == n_undo


def test_sigma_enable_weight_focal(posing):
    cid = posing.set_point2d("head", (480.0, 200.0))
    assert posing.set_sigma(cid, 5.0).sigma == 5.0
    posing.set_enabled(cid, False)
    assert posing.cset.enabled() == [] and posing.result is None or not posing.cset.enabled()
    posing.set_enabled(cid, True)
    posing.set_prior_weight(0.5)
    assert posing.cset.prior_weight == 0.5
    f = posing.camera.focal
    posing.set_focal(2 * f)
    assert posing.camera.focal == 2 * f
    assert np.linalg.norm(posing.landmark_pixels()["head"] - [480, 200]) < 1.0
    posing.undo()
    assert posing.camera.focal == f


def test_limb_sketch_pins_its_ends_and_can_be_reassigned(ch, prior, posing):
    x, px = _truth(ch, prior, posing)
    for name in ("head", "neck", "left_hip", "right_hip", "left_shoulder", "right_shoulder"):
        posing.set_point2d(name, px[name])
    stroke = np.array([px["left_shoulder"], px["left_elbow"], px["left_wrist"]])
    dense = np.concatenate([np.linspace(stroke[i], stroke[i + 1], 15) for i in range(2)])
    sid = posing.sketch_limb(dense, limb="left_arm")
    derived = [c for c in posing.cset if c.source == sid]
    assert {c.id.rsplit(".", 1)[-1] for c in derived} >= {"root", "tip"}
    # the warm solve may bend the elbow the wrong way; the window's background search
    # (cold starts and depth flips) settles it
    req = posing.search_request(starts=4)
    assert posing.offer(req, search(ch, prior, req))
    assert np.linalg.norm(posing.landmark_pixels()["left_wrist"] - px["left_wrist"]) < 10
    posing.set_sketch_limb(sid, "right_arm")
    assert posing.cset.sketches[0]["limb"] == "right_arm" and posing.cset.sketches[0]["id"] == sid
    posing.remove(derived[0].id)  # a sketch's constraint removes the sketch
    assert not posing.cset.sketches and not any(c.source == sid for c in posing.cset)
    posing.undo()
    assert posing.cset.sketches and posing.cset.sketches[0]["id"] == sid


def test_spine_sketch(ch, prior, posing):
    x, px = _truth(ch, prior, posing)
    curve = np.linspace(px["pelvis"], px["neck_base"], 20)
    posing.sketch_spine(curve)
    assert sum(1 for c in posing.cset if c.source) == 4


def test_search_is_offered_and_stale_results_dropped(ch, prior, posing):
    assert posing.search_request() is None  # nothing to solve
    posing.set_point2d("head", (480.0, 300.0))
    assert posing.search_request() is None  # one click: too little to search with
    x, px = _truth(ch, prior, posing, seed=5)
    for name in PHOTO_JOINTS:
        posing.set_point2d(name, px[name])
    req = posing.search_request(hypotheses=3, starts=4)
    res = search(ch, prior, req)
    assert posing.offer(req, res)
    first = res.hypotheses[0]
    # on screen: the search's first answer (the consensus of its minima), unless the
    # pose there was clearly lower than the minimum that answer comes from
    low = first.minimum_energy
    assert posing.hypotheses and (
        np.array_equal(posing.x, first.x) or posing.energy < low - ADOPT_RELATIVE_GAIN * abs(low)
    )
    assert posing.hypotheses[0] is first and first.start == "consensus"
    energies = [h.energy for h in posing.hypotheses[1:]]
    assert energies == sorted(energies)  # the other alternatives by energy
    # the minimum behind the consensus is offered when it looks different
    differs = pose_distance(ch, first.minimum.x, first.x) > SHOWN_MINIMUM_M
    assert any(h is first.minimum for h in posing.hypotheses) == differs
    if len(posing.hypotheses) > 1:
        i = posing.hypothesis_index
        j = posing.cycle_hypothesis()
        assert j == (i + 1) % len(posing.hypotheses)
        assert np.array_equal(posing.x, posing.hypotheses[j].x)
        # undoing the pick goes back to the pose before it, the alternatives kept
        hyps = list(posing.hypotheses)
        assert posing.undo() and posing.hypotheses == hyps and posing.hypothesis_index == i
        assert posing.redo() and posing.hypotheses == hyps and posing.hypothesis_index == j
        assert posing.search_request() is None  # the alternatives are this state's
    posing.set_point2d("head", px["head"] + 3)
    req2 = posing.search_request()
    assert req2 is not None  # an edit: a new search is asked for
    posing.set_point2d("head", px["head"] + 5)
    assert not posing.offer(req2, res)  # the user edited meanwhile


def _consensus_on_screen(ch, prior):
    """The bundled sample's clicks, searched: two minima of nearly equal energy, so the
    consensus sits between them, centimetres from either. (The clicks at 2 px of their
    own: the search at the clicks' own sigmas, whose consensus these tests were made on;
    a click without a sigma is searched at the person's misfit, core.solve.click_sigma.)"""
    from core.body import kinematics as K
    from core.geometry.camera import PinholeCamera
    from core.resources import resource_path

    photo = resource_path("photos/mannequin_kick.jpg")
    side = json.loads(photo.with_suffix(".json").read_text())
    truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    p = Posing.for_image(ch, prior, cam.width, cam.height)
    for n in PHOTO_JOINTS:
        uv = cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
        p.set_point2d(n, uv, sigma=2.0)
    req = p.search_request()
    res = search(ch, prior, req)
    assert res.start == "consensus" and pose_distance(ch, res.minimum.x, res.x) > SHOWN_MINIMUM_M
    assert p.offer(req, res)
    return p, res


def test_the_lowest_minimum_is_an_alternative_beside_a_consensus_that_left_it(ch, prior):
    # its alternatives: the consensus, the lowest minimum, the others by energy
    p, res = _consensus_on_screen(ch, prior)
    assert np.array_equal(p.x, res.x)  # the consensus on screen
    hyps = p.hypotheses
    assert hyps[0] is res.hypotheses[0] and hyps[1] is res.minimum
    assert [h.energy for h in hyps[1:]] == sorted(h.energy for h in hyps[1:])
    assert len(hyps) == len(res.hypotheses) + 1
    # Tab: the most natural pose by the prior, then back to the consensus with Shift+Tab
    assert p.cycle_hypothesis() == 1 and np.array_equal(p.x, res.minimum.x)
    assert p.cycle_hypothesis(-1) == 0 and np.array_equal(p.x, res.x)


def _limb_moved(ch, x, y, limb_root: str) -> float:
    """Mean distance in metres between two poses' joints of one limb (``limb_root`` and
    every joint below it)."""
    from core.body import kinematics as K

    j = ch.joint_index(limb_root)
    ks = [k for k in range(len(ch.joints)) if k == j or below(ch, k, j)]
    P, Q = K.joint_positions(ch, x)[ks], K.joint_positions(ch, y)[ks]
    return float(np.mean(np.linalg.norm(P - Q, axis=1)))


def test_a_drag_of_a_consensus_moves_what_is_dragged(ch, prior):
    # the consensus is no minimum of the user's energy: without its anchor the first
    # mouse move settled the whole figure at the nearest minimum, 4.5 cm away on this
    # sample, the limbs the user was not touching included
    p, res = _consensus_on_screen(ch, prior)
    consensus = p.x.copy()
    px = p.landmark_pixels()["left_wrist"]
    click = np.asarray(p.cset[p.constraint_on("left_wrist")].target)  # where the drag begins
    p.begin_drag("left_wrist")
    req = p.drag_request()
    assert req.anchored
    assert not any(c["id"].startswith("anchor-") for c in p.cset.to_dict()["constraints"])
    p.drag_to(px)  # pressed, not yet moved
    assert pose_distance(ch, p.x, consensus) < 0.01
    assert _limb_moved(ch, p.x, consensus, "rhipjoint") < 0.005  # the other leg stays
    # the window's drag process, from the same snapshot: the same answer, and the
    # energy shown is the user's own (not the anchor's)
    p2, res2 = _consensus_on_screen(ch, prior)
    p2.begin_drag("left_wrist")
    p2.drag_to(px, solve=False)
    req = p2.drag_request()
    assert req.anchored and p2.offer_drag(req, drag_solve(ch, prior, req))
    assert pose_distance(ch, p2.x, res2.x) < 0.01
    assert p2.energy == pytest.approx(p2.solver.energy(p2.cset, p2.x)[0])

    # the anchor gives way as the drag goes further (a far reach is followed)
    def anchor_sigmas(req):
        return {c["sigma"] for c in req.constraints["constraints"] if c["id"].startswith("anchor-")}

    sigma = res.anchor[1]
    assert anchor_sigmas(p.drag_request()) == {sigma}
    p.drag_to(click + (4 * ANCHOR_FADE_PX, 0.0), solve=False)
    assert [round(v / sigma, 9) for v in anchor_sigmas(p.drag_request())] == [4.0]
    # a real move: the wrist follows, the right leg stays where the consensus put it
    p.drag_to(px + (25.0, -15.0))
    p.drag_to(px + (25.0, -15.0))
    assert np.linalg.norm(p.landmark_pixels()["left_wrist"] - (px + (25.0, -15.0))) < 3.0
    p.end_drag()
    assert _limb_moved(ch, p.x, consensus, "rhipjoint") < 0.01
    assert p.energy == pytest.approx(p.solver.energy(p.cset, p.x)[0])
    # undo brings the consensus back, and its anchor with it
    p.undo()
    assert np.array_equal(p.x, consensus)
    p.begin_drag("right_ankle")
    assert p.drag_request().anchored
    p.end_drag()
    # the most natural pose (Tab) has no anchor; back to the consensus (Shift+Tab), it has
    p3, res3 = _consensus_on_screen(ch, prior)
    assert p3.cycle_hypothesis() == 1
    p3.begin_drag("left_wrist")
    assert not p3.drag_request().anchored
    p3.end_drag()
    assert p3.cycle_hypothesis(-1) == 0 and np.array_equal(p3.x, res3.x)
    p3.begin_drag("left_wrist")
    assert p3.drag_request().anchored
    p3.end_drag()
    # an edit settles the figure where the user asks: no anchor after it
    p.set_point2d("head", p.landmark_pixels()["head"] + (3.0, 0.0))
    p.begin_drag("left_wrist")
    assert not p.drag_request().anchored
    p.end_drag()


def test_after_a_far_drag_the_next_press_keeps_the_pose(ch, prior):
    # the anchor gives way during a far drag; kept as it was after the release, the
    # consensus's targets pulled the dragged arm back on the next press (38 cm on this
    # sample after a 150 px drag): the released pose is what the anchor holds now
    p, _ = _consensus_on_screen(ch, prior)
    start = p.landmark_pixels()["left_wrist"].copy()
    p.begin_drag("left_wrist")
    for k in range(1, 11):
        p.drag_to(start + np.array([-0.6, -0.8]) * 15.0 * k)
    p.end_drag()
    released = p.x.copy()
    p.begin_drag("right_ankle")
    assert p.drag_request().anchored
    p.drag_to(p.landmark_pixels()["right_ankle"])  # pressed, not moved
    p.end_drag()
    assert _limb_moved(ch, p.x, released, "lclavicle") < 0.01
    assert pose_distance(ch, p.x, released) < 0.02


def test_a_mirrored_consensus_keeps_its_anchor_mirrored(ch, prior):
    # Mirror pose of a consensus shows the mirrored consensus: its anchor is mirrored
    # along; without it, the solve after the mirror settled the figure 8.4 cm away
    from core.body import mirror

    p, res = _consensus_on_screen(ch, prior)
    want = mirror.mirror_pose(p.character, p.x)
    p.mirror_pose()
    assert pose_distance(ch, p.x, want) < 0.02
    assert p.energy == pytest.approx(p.solver.energy(p.cset, p.x)[0])
    p.begin_drag("left_wrist")
    assert p.drag_request().anchored
    p.end_drag()
    p.undo()
    p.undo()
    assert np.array_equal(p.x, res.x)
    q, _ = _consensus_on_screen(ch, prior)
    q.anchor = None  # the control
    want = mirror.mirror_pose(q.character, q.x)
    q.mirror_pose()
    assert pose_distance(ch, q.x, want) > 0.04


def test_turning_a_joint_of_a_consensus_moves_that_limb(ch, prior):
    # the 3D view's turn (arrow keys) keeps the consensus's anchor outside the turned
    # limb; without it, three 5-degree turns of the left elbow moved the other arm 22 cm
    def turned(keep: bool):
        p, _ = _consensus_on_screen(ch, prior)
        if not keep:
            p.anchor = None
        before = p.x.copy()
        p.select_joint("left_elbow")
        for _ in range(3):
            p.rotate_joint((0.0, 1.0, 0.0), 5.0)
        return p, before

    p, before = turned(True)
    assert _limb_moved(ch, p.x, before, "rclavicle") < 0.01
    assert _limb_moved(ch, p.x, before, "rhipjoint") < 0.01
    assert _limb_moved(ch, p.x, before, "lradius") > 0.02  # the forearm did turn
    assert p.energy == pytest.approx(p.solver.energy(p.cset, p.x)[0])
    q, before = turned(False)  # the control
    assert _limb_moved(ch, q.x, before, "rclavicle") > 0.05


def test_mirroring_a_limb_of_a_consensus_moves_that_limb(ch, prior):
    # Mirror limb poses the other arm; the legs keep the consensus's place (6 cm of
    # settling without its anchor on this sample)
    for keep in (True, False):
        p, _ = _consensus_on_screen(ch, prior)
        if not keep:
            p.anchor = None  # the control
        before = p.x.copy()
        p.mirror_limb("left_arm")
        legs = max(_limb_moved(ch, p.x, before, j) for j in ("lhipjoint", "rhipjoint"))
        assert _limb_moved(ch, p.x, before, "rclavicle") > 0.05  # the copy
        assert (legs < 0.01) if keep else (legs > 0.03)


def test_a_consensus_read_back_gets_its_anchor_from_the_search(ch, prior):
    # a session saved with the consensus on screen, reopened: the window's search does
    # not replace the pose (adopt=False), and the pose gets its anchor back
    from core.solve.constraints import ConstraintSet

    p, res = _consensus_on_screen(ch, prior)
    saved = json.loads(json.dumps({"constraints": p.cset.to_dict(), "pose": p.x.tolist()}))
    for pose, anchored in ((saved["pose"], True), (p.hypotheses[1].x.tolist(), False)):
        q = Posing(ch, prior, ConstraintSet.from_dict(saved["constraints"], ch, "s"), pose)
        req = q.search_request(adopt=False)
        assert q.offer(req, search(ch, prior, req))
        assert np.array_equal(q.x, np.asarray(pose))  # the pose on screen stays
        q.begin_drag("left_wrist")
        assert q.drag_request().anchored == anchored
        q.end_drag()


def test_without_its_anchor_a_consensus_settles_on_the_first_move(ch, prior):
    # the control for the test above: the same press, the anchor dropped
    p, res = _consensus_on_screen(ch, prior)
    consensus = p.x.copy()
    p.anchor = None
    px = p.landmark_pixels()["left_wrist"]
    p.begin_drag("left_wrist")
    p.drag_to(px)
    assert pose_distance(ch, p.x, consensus) > 0.03
    assert _limb_moved(ch, p.x, consensus, "rhipjoint") > 0.02


def test_export_bvh_and_constraint_files(tmp_path, ch, posing):
    from core.mocap.bvh import read_bvh

    posing.set_point2d("head", (480.0, 300.0))
    posing.export_bvh(tmp_path / "p.bvh")
    clip = read_bvh(tmp_path / "p.bvh")
    assert clip.frames.shape[0] == 1
    posing.save_constraints(tmp_path / "c.json")
    other = Posing.for_image(ch, posing.prior, 960, 1280)
    other.load_constraints(tmp_path / "c.json")
    assert [c.to_dict() for c in other.cset] == [c.to_dict() for c in posing.cset]
    assert PHOTO in other.cset.cameras
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "posetrace-constraints", "version": 1,\n "constraints": [1]}')
    with pytest.raises(ConstraintError, match="bad.json"):
        other.load_constraints(bad)
    assert len(other.cset) == 1  # unchanged


def test_pose_checked(ch, prior):
    from core.solve.constraints import ConstraintSet

    cset = ConstraintSet(ch, {PHOTO: default_camera(ch, 640, 480)})
    with pytest.raises(ConstraintError, match="finite"):
        Posing(ch, prior, cset, np.full(ch.n_pose, np.nan))
    with pytest.raises(ConstraintError, match="camera"):
        Posing(ch, prior, ConstraintSet(ch, {}))


def test_a_drag_step_is_bounded_and_release_finishes(ch, prior, posing):
    from core.annotate.posing import DRAG_ITERATIONS

    x, px = _truth(ch, prior, posing)
    for name in PHOTO_JOINTS:
        if name != "left_wrist":
            posing.set_point2d(name, px[name])
    posing.begin_drag("left_wrist")
    far = px["left_elbow"] + [-400.0, -400.0]  # out of the forearm's reach
    steps = [posing.drag_to(far) for _ in range(3)]
    assert all(r.iterations <= DRAG_ITERATIONS for r in steps)
    before = posing.result.energy
    posing.end_drag()
    assert posing.result.energy <= before + 1e-9
    assert posing.solver.options.max_iterations == 100  # restored after each move


def test_bench_drag_reports_every_case(capsys):
    from core.cli.main import main

    assert main(["bench", "drag", "--moves", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"1", "6", "14", "14_consensus", "figure", "render"}
    for case in ("1", "6", "14"):
        assert out[case]["warm_solve"]["median_ms"] > 0
        assert out[case]["cold_solve_baseline"]["median_ms"] > 0
    con = out["14_consensus"]  # the drag of a consensus, anchored, against no anchor
    assert con["anchored"] and con["anchored_over_baseline_median"] > 0
    assert con["warm_anchored"]["settle_cm"] < con["baseline_without_anchor"]["settle_cm"]
    fig = out["figure"]  # a fitted chibi figure: scales fixed while dragging, refitted after
    assert fig["warm_solve"]["median_ms"] > 0 and fig["iterations_per_move_mean"] > 0
    assert fig["proportions_fixed_while_dragging"] and fig["refitted_on_release"]


def test_a_search_result_never_lands_on_another_photo(ch, prior):
    a = Posing.for_image(ch, prior, 960, 1280)
    b = Posing.for_image(ch, prior, 960, 1280)
    x, px = _truth(ch, prior, a)
    for name in PHOTO_JOINTS:
        a.set_point2d(name, px[name])
        b.set_point2d(name, px[name] + 3)
    assert a.edits == b.edits  # same edit count: only the owner tells them apart
    req = a.search_request(starts=2)
    res = search(ch, prior, req)
    assert not b.offer(req, res)
    assert a.offer(req, res)


def test_solver_failures_roll_the_edit_back(posing, monkeypatch):
    cid = posing.set_point2d("head", (480.0, 300.0))
    posing.set_point2d("left_wrist", (560.0, 500.0))
    before, x = json.dumps(posing.cset.to_dict()), posing.x.copy()
    n_undo = len(posing.history)

    def singular(*a, **k):  # a numerical failure inside the solver (numpy, not ours)
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(posing.solver, "solve", singular)
    with pytest.raises(ConstraintError, match="solver failed.*Singular"):
        posing.set_sigma(cid, 1.0)
    assert json.dumps(posing.cset.to_dict()) == before and np.array_equal(posing.x, x)
    assert len(posing.history) == n_undo


def test_a_detector_keypoint_is_corrected_by_dragging_it(posing):
    from core.solve.constraints import Point2D

    posing.cset.add(
        Point2D(
            point="left_wrist", target=(600.0, 400.0), camera=PHOTO, source="keypoints", sigma=6.0
        )
    )
    assert posing.constraint_on("left_wrist") is not None
    posing.begin_drag("left_wrist")
    posing.drag_to((650.0, 420.0))
    posing.end_drag()
    wrist = [c for c in posing.cset if c.point == "left_wrist"]
    assert len(wrist) == 1 and wrist[0].source is None
    assert wrist[0].default_sigma and wrist[0].sigma_value == DEFAULT_SIGMA["point2d"]
    assert np.linalg.norm(posing.landmark_pixels()["left_wrist"] - [650, 420]) < 1.0


def test_undo_waits_for_the_end_of_a_drag(posing):
    posing.set_point2d("head", (480.0, 300.0))
    posing.begin_drag("left_wrist")
    posing.drag_to((600.0, 500.0))
    assert not posing.undo() and len(posing.cset) == 2
    posing.end_drag()
    assert posing.undo() and len(posing.cset) == 1


def test_constraints_from_another_photo_size_are_refused(tmp_path, ch, prior, posing):
    small = Posing.for_image(ch, prior, 640, 480)
    small.set_point2d("head", (320.0, 100.0))
    small.save_constraints(tmp_path / "small.json")
    with pytest.raises(ConstraintError, match="640x480"):
        posing.load_constraints(tmp_path / "small.json")
    assert len(posing.cset) == 0 and posing.camera.width == 960


def test_a_drag_ends_even_when_the_solver_fails_at_release(posing, monkeypatch):
    posing.set_point2d("head", (480.0, 300.0))
    posing.begin_drag("left_wrist")
    posing.drag_to((600.0, 500.0))

    def singular(*a, **k):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(posing.solver, "solve", singular)
    with pytest.raises(ConstraintError, match="solver failed"):
        posing.end_drag()
    assert posing.dragging is None and posing.undo_label() == "drag left wrist"
    with pytest.raises(ConstraintError, match="begin_drag"):
        posing.drag_to((1.0, 1.0))  # no stuck drag moving the point on hover


def test_a_detectors_neck_on_an_offset_point_is_dragged_itself(posing):
    from core.solve.constraints import Point2D

    neck = {"joint": "lowerneck", "offset": [0.0, 0.067, 0.0]}
    cid = posing.cset.add(
        Point2D(point=neck, target=(480.0, 330.0), camera=PHOTO, source="keypoints", sigma=6.0)
    )
    assert posing.pick_click((483.0, 331.0), 10.0) == cid
    assert posing.pick_click((520.0, 331.0), 10.0) is None
    posing.begin_drag(click=cid)
    posing.drag_to((490.0, 340.0))
    posing.end_drag()
    assert len(posing.cset) == 1  # moved, not doubled
    c = posing.cset[cid]
    assert c.source is None and tuple(c.target) == (490.0, 340.0)
    assert np.linalg.norm(posing.point_pixel(neck) - [490, 340]) < 1.0
    assert posing.undo() and posing.cset[cid].source == "keypoints"


def test_starting_a_drag_during_a_drag_keeps_both_undo_steps(posing):
    posing.begin_drag("left_wrist")
    posing.drag_to((600.0, 500.0))
    posing.begin_drag("right_wrist")  # the first drag ends here
    posing.drag_to((300.0, 500.0))
    posing.end_drag()
    assert posing.undo() and len(posing.cset) == 1
    assert posing.undo() and len(posing.cset) == 0


def test_a_search_without_adopt_keeps_the_chosen_pose(ch, prior, posing):
    x, px = _truth(ch, prior, posing, seed=5)
    for name in PHOTO_JOINTS:
        posing.set_point2d(name, px[name])
    req = posing.search_request(starts=4)
    res = search(ch, prior, req)
    worst = max(res.hypotheses, key=lambda h: h.energy)
    reopened = Posing(ch, prior, posing.cset, worst.x)  # the user had chosen this one
    req2 = reopened.search_request(starts=4, adopt=False)
    assert reopened.offer(req2, search(ch, prior, req2))
    assert np.array_equal(reopened.x, worst.x)  # not replaced by the lowest energy
    assert len(reopened.hypotheses) >= 2
    assert any(np.array_equal(h.x, worst.x) for h in reopened.hypotheses)
    assert np.array_equal(reopened.hypotheses[reopened.hypothesis_index].x, worst.x)
