"""The mismatch photo case (core.evaluation.mismatch) and eval --diagnose (core.evaluation.diagnose)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_eval_photo import scaled

from core.body import kinematics as K
from core.body.skeleton import LABELLED_JOINTS, MOCAP_PHOTO_POINTS
from core.evaluation import diagnose as DG
from core.evaluation import mismatch as MM
from core.evaluation import photo as EP

#: no person: the mismatch case's body is then the subject's own
NONE = replace(
    MM.MISMATCH,
    centre_scale=0.0,
    depth_scale=0.0,
    system_scale=0.0,
    soft_scale=0.0,
    girdle_elevation=0.0,
    girdle_retraction=0.0,
    shrug_sd_deg=0.0,
    protraction_sd_deg=0.0,
    spine_sd_deg=0.0,
)
EXACT = EP.HonestConfig(click_noise_px=0.0, swap_prob=0.0)


def _poses(ch, n):
    from core.prior import load_prior
    from core.prior.sample import sample_poses
    from core.resources import DEFAULT_PRIOR, resource_path

    return sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, n, random_state=3).X


def test_without_a_mismatch_the_case_is_the_honest_one(ch):
    sk = {"99": scaled(ch)}
    X = _poses(ch, 3)
    for c in MM.make_cases(ch, X, ["99"] * 3, sk, 0, EXACT, NONE):
        sub = sk["99"]
        P = K.point_positions(sub, c.x, K.compile_points(sub, list(MOCAP_PHOTO_POINTS)))
        np.testing.assert_allclose(c.truth, P, atol=1e-12)
        y = c.true_camera.project(
            K.point_positions(sub, c.x, K.compile_points(sub, list(LABELLED_JOINTS)))
        )
        np.testing.assert_allclose(c.clicks, y, atol=1e-9)
        np.testing.assert_allclose(c.exact, c.true_camera.project(c.truth), atol=1e-9)


def test_a_persons_displacements_ride_on_their_segments_and_mirror(ch):
    rng = np.random.default_rng(0)
    d = MM.system_displacements(rng, MM.MISMATCH)
    names = list(MOCAP_PHOTO_POINTS)
    for a in ("humerus", "radius", "hand", "femur", "tibia", "foot"):
        i, j = names.index("l" + a), names.index("r" + a)
        np.testing.assert_allclose(d[j], d[i] * [-1.0, 1.0, 1.0])  # a system: mirror images
    assert d[names.index("head.mid"), 0] == 0.0  # nothing sideways at the midline
    p = MM.centre_displacements(np.random.default_rng(1), MM.MISMATCH)
    assert not np.allclose(p[names.index("rfemur")], p[names.index("lfemur")] * [-1, 1, 1])
    # a displaced knee moves with the thigh: the same in every pose, in the thigh's frame
    body = ch
    disp = np.zeros((14, 3))
    disp[names.index("ltibia")] = [0.0, 0.0, 0.03]  # 3 cm forwards of the knee
    truth, _ = MM.person_points(body, disp)
    k = names.index("ltibia")
    for x in _poses(ch, 3):
        P, W = K.world_transforms(body, x)
        got = K.point_positions(body, x, K.compile_points(body, [truth[k]]))[0]
        thigh = body.joint_index("lfemur")
        np.testing.assert_allclose(got - P[body.joint_index("ltibia")], W[thigh] @ disp[k])


def test_the_girdle_rises_with_the_arm_and_the_character_is_left_alone(ch):
    names = ch.coord_names
    x = ch.neutral_pose()
    lo = MM.arm_elevation_deg(ch, x, "l")
    m = replace(MM.MISMATCH, shrug_sd_deg=0.0, protraction_sd_deg=0.0)
    # raise the left arm (about the forward axis) until it is well above the shoulder
    best = x.copy()
    i = names.index("lhumerus.rz")
    for v in np.linspace(ch.lower[i], ch.upper[i], 41):
        y = x.copy()
        y[6 + i] = v
        if MM.arm_elevation_deg(ch, y, "l") > MM.arm_elevation_deg(ch, best, "l"):
            best = y
    hi = MM.arm_elevation_deg(ch, best, "l")
    assert hi > lo + 60
    s = ch.joint_index("lhumerus")
    rise = []
    for pose in (x, best):
        body = MM.girdle_body(ch, pose, np.random.default_rng(0), m)
        P0, P1 = K.joint_positions(ch, pose), K.joint_positions(body, pose)
        _, W = K.world_transforms(ch, pose)
        up = W[ch.joint_index("thorax")] @ np.array([0.0, 1.0, 0.0])
        rise.append(float((P1[s] - P0[s]) @ up))
    want = np.linalg.norm(ch.joints[ch.joint_index("lclavicle")].bone) * np.sin(
        np.radians(0.1 * (hi - lo))
    )
    assert rise[1] - rise[0] == pytest.approx(want, rel=0.3)
    assert ch.joints[ch.joint_index("lclavicle")].bone[1] == pytest.approx(0.064, abs=0.01)


def test_the_floor_of_the_mismatch_is_the_real_frames_one_and_the_diagnosis_runs(ch):
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.solve.solver import SolveOptions, Solver

    sk = {"99": scaled(ch)}
    X = _poses(ch, 12)
    honest = EP.make_cases(ch, X, ["99"] * 12, sk, 0, EXACT)
    mis = MM.make_cases(ch, X, ["99"] * 12, sk, 0, EXACT)
    f_h = np.mean([EP.floor_cm(ch, c) for c in honest])
    f_m = np.mean([EP.floor_cm(ch, c) for c in mis])
    assert f_h < 2.0 < f_m < 4.5  # (3.25 cm on 100 validation poses, docs/evaluation.md)
    tp = DG.true_pose(ch, mis[:3], EXACT)
    assert tp["reprojection_exact_px"] > 1.0 and 0 < tp["reprojection_share_of_height"] < 0.1
    mfa = load_prior(resource_path(DEFAULT_PRIOR))
    solver = Solver(ch, mfa, SolveOptions(candidates=3, max_seconds=20.0))
    row = DG.diagnose_case(ch, mis[0], solver, 2, replace(EXACT, fit_proportions=False))
    floor = EP.floor_cm(ch, mis[0])
    assert row["truth"]["floor_cm"] == pytest.approx(floor, abs=1e-3)
    assert row["truth"]["error_cm"] >= floor - 0.05  # the natural pose: at most as good
    # the warm solve ends at a minimum: no higher than where it started
    assert row["warm"]["energy"] <= row["truth"]["energy"] + 1e-6
    assert row["prefers_other"] == (row["chosen_at_or_below_warm"] and not row["same_minimum"])
    s = DG.summary([row])
    assert s["n"] == 1 and s["first_cm"] == row["first_cm"]
    assert "chosen E <= warm E" in DG.table({"summary": s, "poses": [row]})
