"""``posetrace eval --effort``: the corrections count, which detected person is the
target, the render cases (hard kinds, two people), the shared photos' targets and
conventions, and the command end to end on a small set."""

from __future__ import annotations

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
