"""The honest photo case (core.evaluation.photo), subjects' own skeletons (core.data.subjects) and
the annotator landmarks (docs.tools.landmark_fit, LANDMARKS)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import synth

from core.body import kinematics as K
from core.body.skeleton import LABELLED_JOINTS, LANDMARKS, MOCAP_PHOTO_POINTS
from core.data.subjects import load_subject_characters, subject_character
from core.errors import MocapFormatError
from core.evaluation import photo as EP
from core.mocap.asf import parse_asf
from core.resources import data_dir

PHOTOS = data_dir("photos")


def scaled(ch, legs: float = 0.9, arms: float = 1.1):
    """The character with longer arms and shorter legs (a 'subject')."""
    joints = []
    for jt in ch.joints:
        k = legs if jt.name[1:] in ("femur", "tibia") else arms if jt.name[1:] in (
            "humerus", "radius") else 1.0  # fmt: skip
        joints.append(replace(jt, bone=jt.bone * k))
    byname = {jt.name: jt for jt in joints}
    joints = [
        replace(jt, offset=byname[ch.joints[jt.parent].name].bone.copy()) if jt.parent >= 0 else jt
        for jt in joints
    ]
    return type(ch)(joints, ch.lower, ch.upper, {})


def test_a_subjects_asf_gives_its_own_bones_on_the_characters_coordinates(ch):
    sub = scaled(ch)
    asf = parse_asf(synth.character_asf(sub), "subject.asf")
    got = subject_character(ch, asf, "99")
    assert got.coord_names == ch.coord_names and got.names == ch.names
    np.testing.assert_allclose(got.lower, ch.lower)
    for a, b in zip(got.joints, sub.joints, strict=True):
        np.testing.assert_allclose(a.bone, b.bone, atol=1e-5)
        np.testing.assert_allclose(a.offset, b.offset, atol=1e-5)
        np.testing.assert_allclose(a.zero, b.zero)  # the same zero rotations
    # the same pose vector: the same local rotations, the subject's own positions
    x = ch.neutral_pose()
    x[6:] += 0.1
    np.testing.assert_allclose(K.local_rotations(got, x), K.local_rotations(ch, x), atol=1e-12)
    assert not np.allclose(K.joint_positions(got, x), K.joint_positions(ch, x), atol=0.02)


def test_an_asf_with_another_dof_frame_or_a_missing_bone_is_refused(ch):
    text = synth.character_asf(ch)
    asf = parse_asf(text, "s.asf")
    del asf.bones["ltibia"]
    with pytest.raises(MocapFormatError, match="ltibia"):
        subject_character(ch, asf)
    asf = parse_asf(text, "s.asf")
    b = asf.bones["rfemur"]
    asf.bones["rfemur"] = replace(b, axis=b.axis + 20.0)
    with pytest.raises(MocapFormatError, match="rfemur.*axis frame"):
        subject_character(ch, asf)


def test_subject_skeletons_load_from_a_folder_and_are_cached(ch, tmp_path, monkeypatch):
    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path / "cache"))
    d = tmp_path / "subjects" / "07"
    d.mkdir(parents=True)
    (d / "07.asf").write_text(synth.character_asf(scaled(ch)))
    (tmp_path / "subjects" / "08").mkdir()
    (tmp_path / "subjects" / "08" / "08.asf").write_text("not an asf")
    got = load_subject_characters(tmp_path / "subjects", ["07", "08", "09"], ch)
    assert list(got) == ["07"]  # 08 unreadable, 09 absent: said by their absence
    assert list((tmp_path / "cache" / "subjects").glob("*.json"))
    again = load_subject_characters(tmp_path / "subjects", ["07", "08", "09"], ch)
    np.testing.assert_allclose(again["07"].joints[3].bone, got["07"].joints[3].bone)


def _cases(ch, n=4, **kw):
    from core.prior import load_prior
    from core.prior.sample import sample_poses
    from core.resources import DEFAULT_PRIOR, resource_path

    X = sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, n, random_state=2).X
    sk = {"99": scaled(ch)}
    return EP.make_cases(ch, X, ["99"] * n, sk, 0, EP.HonestConfig(**kw)), sk


def test_honest_cases_click_annotator_points_on_the_subjects_skeleton(ch):
    cases, sk = _cases(ch, click_noise_px=0.0, swap_prob=0.0)
    sub = sk["99"]
    for c in cases:
        y = c.true_camera.project(
            K.point_positions(sub, c.x, K.compile_points(sub, list(LABELLED_JOINTS)))
        )
        np.testing.assert_allclose(c.clicks, y)  # exact without noise
        assert c.clicks.shape == (14, 2) and np.all(c.true_camera.depth_of(
            K.joint_positions(sub, c.x)) > 0)  # fmt: skip
        # the solver's camera is the photo's default one, not the true one
        assert c.camera.width == c.true_camera.width and c.camera.height == c.true_camera.height
        assert c.camera.fx == pytest.approx(np.hypot(c.camera.width, c.camera.height))
        assert not np.allclose(c.camera.R, c.true_camera.R)
        # the truth is the subject's, the score of the true pose on the subject is 0
        P = K.point_positions(sub, c.x, K.compile_points(sub, list(MOCAP_PHOTO_POINTS)))
        np.testing.assert_allclose(c.truth, P)
        assert EP.score_cm(sub, c.x, c) < 1e-6
        assert EP.score_cm(ch, c.x, c) > 0.1  # the model's own bones are not the subject's
        # people fill a good part of the photo, inside it
        assert np.all((c.clicks > -0.05 * c.camera.width) & (c.clicks < 1.05 * max(
            c.camera.width, c.camera.height)))  # fmt: skip


def test_noise_and_swaps_are_what_the_config_says(ch):
    exact, _ = _cases(ch, 30, click_noise_px=0.0, swap_prob=0.0)
    noisy, _ = _cases(ch, 30, click_noise_px=3.0, swap_prob=0.0)
    d = np.concatenate([a.clicks - b.clicks for a, b in zip(noisy, exact, strict=True)])
    assert abs(d.std() - 3.0) < 0.4
    swapped, _ = _cases(ch, 30, click_noise_px=0.0, swap_prob=0.5)
    n = sum(len(c.swapped) for c in swapped)
    assert 0.3 * 30 * 6 < n < 0.7 * 30 * 6  # 6 left/right pairs, half of them swapped
    for c, e in zip(swapped, exact, strict=True):
        for a, b in c.swapped:
            i, j = LABELLED_JOINTS.index(a), LABELLED_JOINTS.index(b)
            np.testing.assert_allclose(c.clicks[i], e.clicks[j])


def test_the_floor_is_near_zero_for_the_models_own_skeleton_and_not_for_another(ch):
    cases, _ = _cases(ch, 2, click_noise_px=0.0, swap_prob=0.0)
    own = [replace(c, truth=K.point_positions(ch, c.x, K.compile_points(
        ch, list(MOCAP_PHOTO_POINTS)))) for c in cases]  # fmt: skip
    assert max(EP.floor_cm(ch, c) for c in own) < 0.05
    other = [EP.floor_cm(ch, c) for c in cases]
    assert all(0.05 < f < 5.0 for f in other)
    res = EP.run_methods(ch, cases, {"IK": None}, None, EP.SolveOptions(max_iterations=300))
    assert res["IK"]["n"] == 2 and 0 <= res["IK"]["converged"] <= 1
    assert res["IK"]["mean_cm"] > 0 and len(res["IK"]["errors_cm"]) == 2


def test_landmarks_resolve_on_scaled_characters(ch):
    sub = scaled(ch, legs=1.2)
    for c in (ch, sub):
        crown = c.body_point("head_top")
        bone = c.joints[c.joint_index("head")].bone
        np.testing.assert_allclose(crown.offset, LANDMARKS["head_top"][1] * bone)
    hip = ch.body_point("left_hip")
    j = ch.joint_index("lhipjoint")
    assert hip.joint == j
    x = ch.rest_pose()
    P = K.point_positions(ch, x, K.compile_points(ch, ["left_hip", "left_hip_joint", "head_top",
                                                      "head.end"]))  # fmt: skip
    assert 0.009 < P[0, 0] - P[1, 0] < 0.013  # 1.1 cm outside the hip centre (left is +x)
    assert 0.0 < P[0, 1] - P[1, 1] < 0.006  # and a little higher
    assert 0.10 < P[2, 1] - P[3, 1] < 0.13  # the crown, 11.7 cm above the head bone's end


@pytest.mark.skipif(not (PHOTOS / "annotations.json").is_file(), reason="no labelled photos "
                    f"at {PHOTOS}")  # fmt: skip
def test_landmark_offsets_are_the_measured_ones(ch):
    from docs.tools.landmark_fit import measure

    m = measure(PHOTOS / "annotations.json", ch)
    r, c = m["ratios"], m["character"]
    assert r["crown_over_torso"]["n"] >= 20 and r["hip_width_over_shoulder_width"]["n"] >= 20
    assert LANDMARKS["head_top"][1] == pytest.approx(c["crown_along_head"], abs=1e-3)
    for side, sign in (("left", 1), ("right", -1)):
        joint, (f, off) = LANDMARKS[f"{side}_hip"]
        n = np.linalg.norm(ch.joints[ch.joint_index(joint)].bone)
        assert f == 1.0
        assert sign * off[0] * n == pytest.approx(c["hip_out_m"], abs=2e-4)
        assert off[1] * n == pytest.approx(c["hip_up_m"], abs=2e-4)
    # the MPII upper neck is within a centimetre of the upperneck joint: neck stays it
    assert abs(c["upper_neck_above_upperneck_joint_m"]) < 0.01
    assert LANDMARKS["neck"] == ("upperneck", "joint")
    json.dumps(m)


def test_a_blend_of_priors_is_their_weighted_mixture(ch):
    from core.prior import load_prior
    from core.prior.blend import blend
    from core.prior.gmm import GMM
    from core.resources import DEFAULT_PRIOR, resource_path

    mfa = load_prior(resource_path(DEFAULT_PRIOR))
    Q = mfa.sample(300, random_state=0)
    gmm = GMM(n_components=3, max_iter=20, random_state=0).fit(Q)
    alone = blend([mfa], [1.0])
    np.testing.assert_allclose(alone.score_samples(Q[:20]), mfa.score_samples(Q[:20]), rtol=1e-9)
    both = blend([mfa, gmm], [0.3, 0.7])
    want = np.logaddexp(
        np.log(0.3) + mfa.score_samples(Q[:20]), np.log(0.7) + gmm.score_samples(Q[:20])
    )
    np.testing.assert_allclose(both.score_samples(Q[:20]), want, rtol=1e-9)
    assert both.n_components == mfa.n_components + 3
    E, g, H = both.energy_grad_hess(Q[0])
    assert np.isfinite(E) and g.shape == (ch.n_coords,) and H.shape == (ch.n_coords,) * 2
    with pytest.raises(Exception, match="shares"):
        blend([mfa, gmm], [0.0, 0.0])
