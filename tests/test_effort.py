"""``posetrace eval --effort``: the corrections count, which detected person is the
target, the render cases (hard kinds, two people), the shared photos' targets and
conventions, and the command end to end on a small set."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS
from core.data.dataset import PoseDatabase
from core.evaluation import effort as E
from core.evaluation import effort_cases as C
from core.photo import detect as D

REPO = Path(__file__).resolve().parents[1]
PHOTOS = Path(os.environ.get("POSETRACE_PHOTOS", REPO.parent / "shared" / "data" / "photos"))
needs_photos = pytest.mark.skipif(
    not (PHOTOS / "annotations.json").is_file(),
    reason=f"real labelled photos not found at {PHOTOS} (set POSETRACE_PHOTOS)",
)


def _target(**kw) -> C.Target:
    truth = {n: (100.0 + 10 * k, 50.0 + 40 * k) for k, n in enumerate(PHOTO_JOINTS)}
    base = dict(
        name="t",
        kind="plain",
        truth=truth,
        convention={n: n for n in PHOTO_JOINTS},
        box=(100.0, 50.0, 130.0, 520.0),
        pick=(160.0, 300.0),
        subject=True,
    )
    base.update(kw)
    return C.Target(**base)


def test_a_joint_needs_correcting_past_a_tenth_of_the_box_or_when_missing():
    t = _target()
    pts = {n: np.array(p) for n, p in t.truth.items()}
    assert E.corrections(pts, t) == (0, [])
    tol = 0.1 * 520.0
    pts["left_knee"] = pts["left_knee"] + (tol + 1, 0.0)
    pts["right_wrist"] = pts["right_wrist"] + (tol - 1, 0.0)  # within: no correction
    pts["head"] = None  # the detector had no sure point there
    n, which = E.corrections(pts, t)
    assert n == 2 and set(which) == {"left_knee", "head"}
    del pts["neck"]
    assert E.corrections(pts, t)[0] == 3


def test_the_target_is_the_person_overlapping_its_box_most():
    t = _target(others=[(300.0, 50.0, 130.0, 520.0)])

    def person(box):
        return D.DetectedPerson(np.zeros((33, 2)), np.ones(33), np.zeros((33, 3)), box, 1.0)

    assert E.is_target(person((105.0, 60.0, 120.0, 500.0)), t)
    assert not E.is_target(person((290.0, 60.0, 130.0, 500.0)), t)  # the other person
    assert not E.is_target(person((1000.0, 60.0, 50.0, 50.0)), t)  # nobody there
    assert not E.is_target(None, t)


def test_distribution_of_counts():
    d = E.distribution([0, 0, 1, 3, 4, 10])
    assert d == {"mean": 3.0, "median": 2.0, "share_le3": 0.667, "share_le1": 0.5, "share_0": 0.333}


@pytest.fixture(scope="module")
def tiny_db(ch):
    """Test-subject poses near the mean pose (no mocap data needed)."""
    rng = np.random.default_rng(3)
    n = 60
    q = rng.normal(scale=0.15, size=(n, ch.n_pose - 6))
    root = np.zeros((n, 6))
    root[:, 1] = 0.95
    root[:, 3:] = rng.normal(scale=0.3, size=(n, 3))
    return PoseDatabase(
        q, root, np.zeros(n, int), np.arange(n), np.array(["c"]), np.array(["02"]),
        np.array(["bvh"]), np.array([30.0]), 30.0, np.array(ch.coord_names), {},
    )  # fmt: skip


def test_render_cases_are_deterministic_and_hard_as_named(ch, tiny_db):
    a = list(C.render_specs(ch, tiny_db, 3, seed=5))
    b = list(C.render_specs(ch, tiny_db, 3, seed=5))
    assert [s["kind"] for s in a] == [k for k in C.RENDER_KINDS for _ in range(3)]
    for s, t in zip(a, b, strict=True):
        assert all(np.array_equal(x, y) for x, y in zip(s["poses"], t["poses"], strict=True))
        assert np.allclose(s["camera"].R, t["camera"].R)
    for s in a:
        cam, x = s["camera"], s["poses"][0]
        px = C.truth_pixels(ch, x, cam)
        up = np.subtract(px["neck"], np.mean([px["left_ankle"], px["right_ankle"]], axis=0))
        angle = math.degrees(math.atan2(up[0], -up[1]))  # 0: the body upright in the image
        if s["kind"] == "upside_down":
            assert abs(angle) > 120, angle
        if s["kind"] == "horizontal":
            assert 45 < abs(angle) < 135, angle
        if s["kind"] == "from_above":
            assert cam.center[1] - K.joint_positions(ch, x)[:, 1].mean() > 2.0
        if s["kind"] == "small":
            ys = [p[1] for p in px.values()]
            assert (max(ys) - min(ys)) / cam.height < 0.25
        assert len(s["poses"]) == (2 if s["kind"] in ("beside", "overlap") else 1)


@needs_photos
def test_the_shared_photos_give_56_targets_in_their_own_conventions():
    ts = C.photo_targets(PHOTOS)
    assert len(ts) == 56
    assert sum(t.subject for t in ts) == 11  # photos with one labelled person
    mpii = next(t for t in ts if t.kind == "photo:mpii")
    assert mpii.convention["head"] == "head_top" and mpii.convention["neck"] == "neck"
    coco = next(t for t in ts if t.kind == "photo:coco")
    assert coco.convention["head"] == "nose" and "neck" not in coco.truth
    crowd = next(t for t in ts if t.kind == "photo:crowdpose")
    assert crowd.convention["head"] == "head_top"
    for t in ts:
        x, y, w, h = t.box
        assert x - 1 <= t.pick[0] <= x + w + 1 and y - 1 <= t.pick[1] <= y + h + 1


def test_head_and_neck_are_built_between_the_shoulders_and_the_ears():
    kp = np.zeros((33, 2))
    kp[D.INDEX["left_shoulder"]] = (90, 200)
    kp[D.INDEX["right_shoulder"]] = (110, 200)
    kp[D.INDEX["left_ear"]] = (95, 150)
    kp[D.INDEX["right_ear"]] = (105, 150)
    kp[D.INDEX["nose"]] = (100, 155)
    p = D.DetectedPerson(kp, np.ones(33), np.zeros((33, 3)), (90.0, 100.0, 20.0, 100.0), 1.0)
    pts = D.head_neck_points(p)
    assert np.allclose(pts["nose"], (100, 155))
    for name, f in D.HEAD_NECK_ALONG.items():
        assert np.allclose(pts[name], (100, 200 - 50 * f))
    p.confidence[:] = 0.2
    assert D.head_neck_points(p) == {}


# --- finding the person ------------------------------------------------------------------------


@pytest.mark.parametrize("degrees", [90, 180, 270])
def test_a_person_found_in_the_turned_photo_is_turned_back_onto_the_photo(degrees):
    from core.photo import find as F

    rgb = np.zeros((60, 100, 3), np.uint8)
    spots = {(12, 7): 255, (80, 40): 128}  # (x, y) -> a marked pixel
    for (x, y), v in spots.items():
        rgb[y, x] = v
    t = F.turn(rgb, degrees)
    kp = np.zeros((33, 2))
    world = np.zeros((33, 3))
    for k, v in enumerate(spots.values()):
        yy, xx = np.argwhere(t[:, :, 0] == v)[0]
        kp[k] = (xx + 0.5, yy + 0.5)  # the pixel's centre in the turned photo
    world[0] = (0.3, -0.2, 0.1)
    p = D.DetectedPerson(kp, np.ones(33), world, (0.0, 0.0, 1.0, 1.0), 1.0)
    back = F.turned_back(p, degrees, 100, 60)
    for k, (x, y) in enumerate(spots):
        assert np.allclose(back.keypoints[k], (x + 0.5, y + 0.5)), (k, back.keypoints[k])
    # the 3D guess turns with the image: its x, y follow the pixels' directions
    a, b = back.keypoints[1] - back.keypoints[0], kp[1] - kp[0]
    wa = back.world[0, :2]
    ang = math.atan2(a[1], a[0]) - math.atan2(b[1], b[0])
    rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    assert np.allclose(wa, rot @ world[0, :2], atol=1e-9)
    assert back.world[0, 2] == world[0, 2]


# --- the repair -----------------------------------------------------------------------------


def _detected_set(ch):
    from core.annotate.posing import default_camera
    from core.solve.constraints import ConstraintSet

    rng = np.random.default_rng(1)
    kp = rng.uniform(100, 500, size=(33, 2))
    world = rng.normal(scale=0.3, size=(33, 3))
    conf = rng.uniform(0.3, 1.0, size=33)
    p = D.DetectedPerson(kp, conf, world, (100.0, 100.0, 400.0, 400.0), 1.0)
    cset = ConstraintSet(ch, cameras={"photo": default_camera(ch, 640, 480)})
    cset.extend(D.to_constraints(ch, p, "photo"))
    return p, cset


def test_the_swapped_set_exchanges_the_detectors_left_and_right_only(ch):
    from core.photo.repair import mirror_name, swapped
    from core.solve.constraints import Point2D

    p, cset = _detected_set(ch)
    cset.add(Point2D(point="left_wrist", target=(5.0, 6.0), camera="photo", id="mine"))
    s = swapped(cset)
    for c in cset:
        d = s[c.id]
        if c.id == "mine" or c.id == "det-nose":
            assert tuple(d.target) == tuple(c.target)  # the user's click and the nose stay
        elif c.kind == "point2d":
            o = cset["det-" + mirror_name(c.id.removeprefix("det-"))]
            assert tuple(d.target) == tuple(o.target) and d.sigma == o.sigma
            assert d.point == c.point  # on the same body point
            assert d.enabled == o.enabled
    # a limb bone takes its mirror's direction; a bone across the body turns round
    w = p.world
    u = w[D.INDEX["right_elbow"]] - w[D.INDEX["right_shoulder"]]
    assert np.allclose(s["det-depth-left_shoulder-left_elbow"].direction, u / np.linalg.norm(u))
    v = w[D.INDEX["left_shoulder"]] - w[D.INDEX["right_shoulder"]]
    assert np.allclose(s["det-depth-left_shoulder-right_shoulder"].direction, v / np.linalg.norm(v))
    assert swapped(s).to_dict() == cset.to_dict()  # swapping twice changes nothing


def _body(cx, cy, height, conf=0.95, sure=33):
    """A synthetic person: 33 landmarks spread over a box of this height at (cx, cy),
    its 3D guess the same shape (one body), ``sure`` of them at ``conf``."""
    rng = np.random.default_rng(int(cx + cy))
    u = rng.uniform(-0.5, 0.5, size=(33, 2)) * (0.4, 1.0)
    kp = np.column_stack([cx + u[:, 0] * height, cy + u[:, 1] * height])
    world = np.column_stack([u[:, 0] * 1.7, u[:, 1] * 1.7, np.zeros(33)])
    c = np.full(33, 0.1)
    c[:sure] = conf
    lo, hi = kp.min(0), kp.max(0)
    return D.DetectedPerson(kp, c, world, (*lo, *(hi - lo)), 1.0)


def test_the_person_an_annotator_means_is_complete_and_central_not_only_largest():
    from core.photo import find as F

    w, h = 1280, 960
    bystander = _body(120, 500, 900, conf=0.9)  # nearer the camera, at the edge
    bystander.keypoints[:12, 0] -= 300  # half of it out of the photo
    bystander.box = (0.0, 50.0, 260.0, 900.0)
    athlete = _body(640, 480, 500, conf=0.95)
    called = []
    found = F.decide([bystander, athlete], lambda deg: called.append(deg) or [], w, h)
    assert found.person is athlete and not called  # sure upright: no turned search
    assert "most complete and central of 2 people" in found.why
    assert "the largest has" in found.why
    assert F.decide([bystander, athlete], lambda deg: [], w, h, "largest").person is bystander
    assert F.decide([bystander, athlete], lambda deg: [], w, h, (640.0, 480.0)).person is athlete


def test_nobody_upright_then_the_turned_photo_is_searched_and_said():
    from core.photo import find as F

    lying = _body(640, 480, 500)
    calls = []

    def turned(deg):
        calls.append(deg)
        return [lying] if deg == 270 else []

    found = F.decide([], turned, 1280, 960)
    assert found.person is lying and found.turned == 270
    assert calls == [90, 270]  # stops at the first sure result
    assert "turned 270 degrees" in found.why
    nobody = F.decide([], lambda deg: [], 1280, 960)
    assert nobody.person is None and nobody.why == "nobody found"


def test_two_bodies_merged_into_one_skeleton_are_flagged():
    from core.photo import find as F

    one = _body(640, 480, 500)
    assert F.body_oddity(one) < 0.01
    merged = _body(640, 480, 500)
    legs = [
        D.INDEX[n] for n in D.MAPPING if "hip" in n or "knee" in n or "ankle" in n or "foot" in n
    ]
    merged.keypoints[legs] = merged.keypoints[legs] * 1.8 - (640 * 0.8, 480 * 0.8) + (250, 0)
    assert F.body_oddity(merged) > F.ODD  # another person's legs under this one's body


SAMPLE = REPO / "resources" / "photos" / "mannequin_kick.jpg"
needs_detector = pytest.mark.skipif(not D.available(), reason=D.install_hint())


@needs_detector
def test_posetrace_solve_says_when_a_detected_pose_is_unlike_a_persons(tmp_path, capsys, ch):
    from core.annotate.posing import default_camera
    from core.cli.main import main
    from core.photo.repair import detected_set

    with D.BlazePose() as det:
        from core.photo.find import find_person

        found = find_person(det, D.read_rgb(SAMPLE))
    assert found.person is not None and "one person found" in found.why
    good = detected_set(ch, found.person, default_camera(ch, 960, 1280))
    good.save(tmp_path / "good.json")
    # the same points scrambled: no person stands like that
    bad_person = D.DetectedPerson(
        found.person.keypoints[np.random.default_rng(0).permutation(33)],
        found.person.confidence,
        found.person.world,
        found.person.box,
        1.0,
    )
    detected_set(ch, bad_person, default_camera(ch, 960, 1280)).save(tmp_path / "bad.json")
    assert main(["solve", str(tmp_path / "good.json"), "--try-swap"]) == 0
    err = capsys.readouterr().err
    assert "unlike a person's" not in err
    assert main(["solve", str(tmp_path / "bad.json"), "--max-seconds", "3"]) == 0
    err = capsys.readouterr().err
    assert "unlike a person's" in err and "place the figure with 4 clicks" in err


@needs_detector
def test_session_review_lists_the_joints_to_check_per_photo_worst_first(tmp_path, capsys, ch):
    import shutil

    from core.cli.main import main

    photo = tmp_path / "kick.jpg"
    shutil.copy(SAMPLE, photo)
    blank = tmp_path / "blank.png"
    import cv2

    cv2.imwrite(str(blank), np.full((240, 320, 3), 128, np.uint8))
    s = tmp_path / "s.json"
    assert main(["session", "new", str(photo), str(blank), "-o", str(s)]) == 0
    assert main(["session", "review", str(s)]) == 0
    assert "no detected points" in capsys.readouterr().out
    assert main(["session", "detect", str(s)]) == 0
    assert main(["session", "review", str(s)]) == 0
    assert "not solved yet" in capsys.readouterr().out
    assert main(["session", "solve", str(s)]) == 0
    capsys.readouterr()
    assert main(["session", "review", str(s), "--json"]) == 0
    rows = {r["image"]: r for r in json.loads(capsys.readouterr().out)["items"]}
    kick = rows["kick.jpg"]
    scores = [c["score"] for c in kick["checks"]]
    assert scores == sorted(scores, reverse=True) and len(scores) == 14
    assert kick["verdict"]["level"] in ("ok", "unsure")
    assert kick["to_check"] == [c["joint"] for c in kick["checks"] if c["score"] > 0.5]
    assert rows["blank.png"]["verdict"]["text"].startswith("no detected points")
    assert main(["session", "review", str(s)]) == 0
    out = capsys.readouterr().out
    assert "items[0] kick.jpg:" in out and "joints to check on 2 photos" in out


def _person_of_pose(ch, x, cam):
    """A perfect detection of pose ``x``: each BlazePose point at its body point's
    pixel, its 3D guess the body points in the camera's axes, everything sure."""
    from core.photo.keypoints import nose_point
    from core.solve.constraints import resolve_point

    kp = np.zeros((33, 2))
    world = np.zeros((33, 3))
    names = list(D.MAPPING) + ["nose"]
    specs = [D.body_point(n) for n in D.MAPPING] + [nose_point(ch)]
    pts = K.compile_points(ch, [resolve_point(ch, s, n) for s, n in zip(specs, names, strict=True)])
    P = K.point_positions(ch, x, pts)
    for n, p3, uv in zip(names, P, cam.project(P), strict=True):
        kp[D.INDEX[n]] = uv
        world[D.INDEX[n]] = cam.R @ p3 + cam.t
    lo, hi = kp[[D.INDEX[n] for n in names]].min(0), kp[[D.INDEX[n] for n in names]].max(0)
    return D.DetectedPerson(kp, np.full(33, 0.95), world, (*lo, *(hi - lo)), 1.0)


def test_check_me_puts_an_unsure_or_misplaced_point_first(ch):
    from core.annotate.posing import default_camera
    from core.photo.doubt import DOUBTFUL, check_scores, doubtful
    from core.solve.constraints import ConstraintSet

    cam = default_camera(ch, 960, 1280)
    x = ch.neutral_pose()
    p = _person_of_pose(ch, x, cam)

    def checks(person):
        cset = ConstraintSet(ch, cameras={"photo": cam})
        cset.extend(D.to_constraints(ch, person, "photo"))
        return check_scores(ch, cset, x)

    calm = checks(p)
    assert len(calm) == 14 and all(c.score < DOUBTFUL for c in calm)  # a perfect detection
    p.confidence[D.INDEX["left_knee"]] = 0.2
    worst = checks(p)[0]
    assert worst.joint == "left_knee" and worst.reason() == "unsure"
    p.confidence[D.INDEX["left_knee"]] = 0.95
    p.keypoints[D.INDEX["right_wrist"]] += (150.0, 90.0)  # on something else: the bone is odd
    got = checks(p)
    assert got[0].joint == "right_wrist" and got[0].oddity > 0.3
    assert [c.joint for c in doubtful(got)][:1] == ["right_wrist"]
    assert got[0].to_dict()["why"] in ("its limb's length is odd", "the solve moved it")


def _with_torso(p, cx, cy, length=150.0):
    """``p`` with its shoulders and hips placed: the torso centred at (cx, cy)."""
    for n, (dx, dy) in {
        "left_shoulder": (40, -0.5), "right_shoulder": (-40, -0.5),
        "left_hip": (30, 0.5), "right_hip": (-30, 0.5),
    }.items():  # fmt: skip
        p.keypoints[D.INDEX[n]] = (cx + dx, cy + dy * length)
    return p


class _FakeDetector:
    """The landmark model of a photo with ``hidden`` in it: a region around it finds
    it; the calls are kept."""

    def __init__(self, hidden):
        import threading

        self.lock = threading.Lock()
        self.hidden, self.rois = hidden, []

    def landmarks(self, rgb, score, roi):
        self.rois.append(roi)
        return self.hidden if roi[2] >= 400 else None


def test_a_click_on_someone_every_source_missed_finds_them_around_the_click():
    """In a crowd the person detector's regions hold several people and the landmark
    model reads the nearest; a click on a missed person's torso (eval --effort: the
    user's pick) now looks there instead of taking whoever is nearest."""
    from core.photo import find as F

    rgb = np.zeros((960, 1280, 3), np.uint8)
    found = _with_torso(_body(400, 480, 500), 400, 480)
    missed = _with_torso(_body(800, 470, 480), 800, 470)
    det = _FakeDetector(missed)
    assert F.person_at(det, rgb, (405, 490), [found]) is found and det.rois == []
    assert D.choose([found], (800, 470)) is found  # what a pick took before: the wrong one
    assert F.person_at(det, rgb, (800, 470), [found]) is missed
    sides = sorted(r[2] for r in det.rois)
    assert sides == sorted([0.3 * 960, 0.5 * 960, 0.8 * 960, 1.3 * max(found.box[2:])])
    assert all(r[:2] == (800.0, 470.0) and r[3] == 0.0 for r in det.rois)
    assert F.torso_distance(missed, 800, 470) < F.AT_CLICK
    # a result whose torso is elsewhere (the neighbour read again) is not taken: the
    # click falls back to the people found (the box holding it, else the nearest)
    assert F.person_at(_FakeDetector(found), rgb, (800, 470), [found]) is found
    assert F.person_at(_FakeDetector(found), rgb, (800, 470), []) is None
    # of two people whose torsos are at the click, the nearer (not the more visible,
    # though their boxes overlap)
    behind = _with_torso(_body(440, 500, 500, conf=0.5), 440, 540)
    assert D.iou(behind.box, found.box) > 0.5
    assert F.torso_distance(found, 435, 530) < F.AT_CLICK
    assert F.person_at(det, rgb, (435, 530), [found, behind]) is behind
    # a pick replaces the person the photo has: of two torsos at the click, the other
    assert F.known_person_at([found, behind], (435, 530), current=behind) is found
    assert F.person_at(det, rgb, (435, 530), [found, behind], current=behind) is found
    # the photo's person alone at the click, nobody else around it: it stays
    alone = _FakeDetector(found)
    assert F.person_at(alone, rgb, (405, 490), [found], current=found) is found
    assert alone.rois  # it looked around first
    got = F.at_pixel(det, rgb, (800, 470), F.Found(found, [found], "one person found"))
    assert got.person is missed and set(map(id, got.people)) == {id(found), id(missed)}
    assert got.why == "the person at the click, found around it"
    none = F.at_pixel(_FakeDetector(found), rgb, (800, 470), F.Found(None, [], "nobody found"))
    assert none.person is None and none.why == "nobody found at the click"
