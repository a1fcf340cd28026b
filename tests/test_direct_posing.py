"""Direct posing in the model (core.annotate.posing, no Qt): select a joint, turn it (an
orientation3d constraint the solver keeps), mirror the pose or a limb, swap the photo's
left and right, pick an alternative; each one undoable edit."""

from __future__ import annotations

import numpy as np
import pytest

from core.annotate.changes import Change
from core.annotate.posing import Posing
from core.body import kinematics as K
from core.body import mirror
from core.body.skeleton import PHOTO_JOINTS
from core.errors import ConstraintError
from core.prior.sample import sample_poses
from core.solve.constraints import Orientation3D, Point2D


def angle_deg(A, B) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1))))


def frame(p: Posing, name: str) -> np.ndarray:
    return K.world_transforms(p.character, p.x)[1][p.character.joint_index(name)]


def clicked(ch, prior, seed=4, sigma=None) -> tuple[Posing, dict]:
    """A photo with the 14 joints of a natural pose clicked where they are (``sigma``:
    the clicks'; default the window's)."""
    p = Posing.for_image(ch, prior, 960, 1280)
    x = sample_poses(prior, ch, 1, random_state=seed).X[0].copy()
    x[[0, 2]] = p.standing_pose()[[0, 2]]
    px = p.landmark_pixels(x)
    for n in PHOTO_JOINTS:
        p.set_point2d(n, px[n], sigma=sigma)
    p.x = x  # solved from where the clicks came from: the clicks are met
    p.solve()
    return p, px


def test_select_joint_by_landmark_or_joint(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    seen = []
    p.changed.connect(seen.append)
    assert p.select_joint("left_elbow") == "lradius" and p.selected == "lradius"
    assert p.select_joint("rfemur") == "rfemur"
    assert p.select_joint("head") == "head"
    assert p.select_joint(None) is None and p.selected is None
    assert seen.count(Change.SELECTION) == 4
    with pytest.raises(ConstraintError, match="nosuch"):
        p.select_joint("nosuch")


def test_turning_a_joint_on_a_fresh_photo_turns_only_that_joint(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    x0 = p.x.copy()
    W0 = frame(p, "lhumerus")
    pelvis0 = K.world_transforms(ch, x0)[1][0]
    p.select_joint("left_shoulder")
    cid = p.rotate_joint((0.0, 0.0, 1.0), 30.0)
    c = p.cset[cid]
    assert isinstance(c, Orientation3D) and c.joint == "lhumerus"
    # the arm went where it was turned (the constraint holds it), the body stayed
    assert angle_deg(frame(p, "lhumerus"), np.asarray(c.rotation)) < 1.5
    assert angle_deg(frame(p, "lhumerus"), W0) == pytest.approx(30.0, abs=2.0)
    assert np.linalg.norm(p.x[:3] - x0[:3]) < 0.01
    assert angle_deg(K.world_transforms(ch, p.x)[1][0], pelvis0) < 1.0
    # the constraint is the user's: saved, and only it (nothing held behind their back)
    assert [k.kind for k in p.cset] == ["orientation3d"]
    # turning again changes the same constraint, and the run is one undo step
    assert p.rotate_joint((0.0, 0.0, 1.0), 10.0) == cid
    assert angle_deg(frame(p, "lhumerus"), W0) == pytest.approx(40.0, abs=2.0)
    assert p.undo_label() == "turn left shoulder"
    assert p.undo()
    assert len(p.cset) == 0 and np.allclose(p.x, x0)


def test_a_turn_fixes_a_limbs_depth_while_the_clicks_hold(ch, prior):
    """The use on a photo: a forearm whose depth the clicks cannot tell (towards or
    away from the camera) turned to its mirror image in depth. It stays turned; the
    clicks of the rest of the body stay met, the arm's own as far as perspective lets
    a limb turned in depth keep its projection."""
    for seed in range(1, 60):
        p, px = clicked(ch, prior, seed=seed)
        view = p.camera.R[2]  # the camera's viewing direction in the world
        bone = ch.joints[ch.joint_index("lradius")].bone
        d = frame(p, "lradius") @ bone
        d /= np.linalg.norm(d)
        if 0.3 < abs(d @ view) < 0.6:  # clearly towards or away from the camera
            break
    flipped = d - 2 * (d @ view) * view
    axis = np.cross(d, flipped)
    deg = np.degrees(np.arccos(np.clip(d @ flipped, -1, 1)))
    p.select_joint("left_elbow")
    p.rotate_joint(axis, deg)
    got = frame(p, "lradius") @ bone
    got /= np.linalg.norm(got)
    assert np.degrees(np.arccos(np.clip(got @ flipped, -1, 1))) < 8.0
    after = p.landmark_pixels()
    rest = [n for n in PHOTO_JOINTS if n not in ("left_elbow", "left_wrist", "left_shoulder")]
    # within 2.5 click sigmas (2 px): the solve trades the arm's clicks a little against
    # the body's; the annotator hips, 1.1 cm outside the hip joints, move most (4.2 px)
    assert max(np.linalg.norm(after[n] - px[n]) for n in rest) < 5.0
    assert max(np.linalg.norm(after[n] - px[n]) for n in PHOTO_JOINTS) < 15.0


def test_turns_that_cannot_be_made_are_refused_and_change_nothing(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    x0 = p.x.copy()
    with pytest.raises(ConstraintError, match="select a joint first"):
        p.rotate_joint((0, 1, 0), 5)
    p.select_joint("left_wrist")  # lhand: rigid in this character
    with pytest.raises(ConstraintError, match="left wrist cannot turn: it is rigid"):
        p.rotate_joint((0, 1, 0), 5)
    with pytest.raises(ConstraintError, match="turn axis"):
        p.rotate_joint((0, 0, 0), 5, joint="left_knee")
    with pytest.raises(ConstraintError, match="turn angle"):
        p.rotate_joint((0, 0, 1), float("nan"), joint="left_knee")
    assert len(p.cset) == 0 and np.array_equal(p.x, x0) and not p.can_undo()


def test_a_hinge_turned_about_another_axis_is_helped_by_the_joints_above(ch, prior):
    """A knee bends about one axis only; turned about another, the hip turns the thigh
    so the shin points as asked."""
    p = Posing.for_image(ch, prior, 960, 1280)
    knee = ch.joints[ch.joint_index("ltibia")]
    W0 = frame(p, "ltibia")
    axis = W0 @ np.cross(knee.frame[:, 0], [0.0, 1.0, 0.0])  # across the hinge
    cid = p.rotate_joint(axis, 20.0, joint="left_knee")
    shin = ch.joints[ch.joint_index("ltibia")].bone
    want = np.asarray(p.cset[cid].rotation) @ shin
    got = frame(p, "ltibia") @ shin
    cos = want @ got / np.linalg.norm(want) / np.linalg.norm(got)
    assert np.degrees(np.arccos(min(1.0, cos))) < 5.0
    assert (
        angle_deg(
            frame(p, "lfemur"),
            K.world_transforms(ch, p.standing_pose())[1][ch.joint_index("lfemur")],
        )
        > 5.0
    )  # the hip did it


def test_turned_joints_below_turn_along(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    fore = p.rotate_joint((1.0, 0.0, 0.0), 20.0, joint="lradius")
    R_fore = np.asarray(p.cset[fore].rotation).copy()
    p.rotate_joint((0.0, 0.0, 1.0), 25.0, joint="lhumerus")
    moved = np.asarray(p.cset[fore].rotation)
    assert angle_deg(moved, R_fore) == pytest.approx(25.0, abs=1.0)
    assert angle_deg(frame(p, "lradius"), moved) < 2.0


def test_mirror_pose_mirrors_the_pose_and_its_constraints_as_one_edit(ch, prior):
    # exact clicks held at 2 px: what the mirror keeps is measured, not how far looser
    # clicks let the prior move the figure (2.8 cm at 4 px)
    p, _ = clicked(ch, prior, sigma=2.0)
    n0 = len(p.cset)
    p.pin("right_ankle")
    p.rotate_joint((0, 1, 0), 10, joint="lfemur")
    pin = next(c for c in p.cset if c.kind == "fixed")
    S, c0 = mirror.sagittal_reflection(ch, p.x)
    t_pin = np.asarray(pin.target).copy()
    xm, before = p.x.copy(), p.cset.to_dict()
    clicks0 = {c.id: c.point for c in p.clicks()}
    assert p.mirror_pose() == n0 + 2
    want = mirror.mirror_pose(ch, xm)
    # each click on the other side's body point, where the mirrored figure has it
    px = p.landmark_pixels(want)
    for c in p.clicks():
        assert c.enabled and c.point == mirror.mirror_landmark(clicks0[c.id])
        assert np.linalg.norm(np.asarray(c.target) - px[c.point]) < 1e-6
    pin = p.cset[pin.id]
    assert pin.point == "left_ankle"
    assert np.allclose(pin.target, S @ (t_pin - c0) + c0)
    turned = next(c for c in p.cset if c.kind == "orientation3d")
    assert turned.joint == "rfemur"
    # the pose is the mirror, and stays it (the solver only settles what the
    # skeleton's small left/right differences leave of the mirrored pins and turns)
    P, Pm = K.joint_positions(ch, want), K.joint_positions(ch, p.x)
    assert np.linalg.norm(P - Pm, axis=1).mean() < 0.02
    p.set_sigma(pin.id, 0.02)  # another edit, another solve: still the mirror
    assert np.linalg.norm(P - K.joint_positions(ch, p.x), axis=1).mean() < 0.02
    p.undo()
    assert p.undo_label() == "mirror pose"
    p.undo()
    assert p.cset.to_dict() == before and np.allclose(p.x, xm)


def test_mirror_pose_without_constraints_is_exactly_the_mirror(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    p.x = sample_poses(prior, ch, 1, random_state=9).X[0].copy()
    x = p.x.copy()
    assert p.mirror_pose() == 0
    assert np.allclose(p.x, mirror.mirror_pose(ch, x))
    p.mirror_pose()
    assert np.abs(p.x - x).max() < 1e-6


def test_mirror_limb_poses_the_other_limb(ch, prior):
    p, _ = clicked(ch, prior)
    with pytest.raises(ConstraintError, match="select a joint of an arm or a leg"):
        p.mirror_limb()
    p.select_joint("chest")
    with pytest.raises(ConstraintError, match="on no arm or leg"):
        p.mirror_limb()
    p.select_joint("left_elbow")
    x = p.x.copy()
    assert p.mirror_limb() == "right_arm"
    want = mirror.mirror_limb(ch, x, "left_arm")
    # the right arm's joints are held where the mirror put them, its clicks moved there
    held = sorted(c.joint for c in p.cset if c.kind == "orientation3d")
    assert held == ["rhumerus", "rradius"]
    px = p.landmark_pixels(want)
    for c in p.clicks():
        if c.point in ("right_elbow", "right_wrist"):
            assert c.enabled and np.linalg.norm(np.asarray(c.target) - px[c.point]) < 1e-6
    A, B = K.local_rotations(ch, want), K.local_rotations(ch, p.x)
    for name in ("rhumerus", "rradius"):
        j = ch.joint_index(name)
        assert angle_deg(A[j], B[j]) < 5.0, name
    assert p.undo_label() == "mirror left arm"
    p.undo()
    assert np.allclose(p.x, x)


def test_swap_sides_swaps_the_photos_left_and_right(ch, prior):
    p, px = clicked(ch, prior)
    before = {c.id: (c.point, tuple(c.target)) for c in p.clicks()}
    assert p.swap_sides() == 12  # head and neck have no side
    for c in p.clicks():
        point, target = before[c.id]
        assert c.point == mirror.mirror_landmark(point) and tuple(c.target) == target
    assert p.result is not None  # solved again
    p.undo()
    assert {c.id: (c.point, tuple(c.target)) for c in p.clicks()} == before


def test_a_detectors_offset_clicks_change_side_with_their_names(ch, prior):
    """A detector's click on an offset point is known by its id (det-NAME): swapped to
    the other side, it is that side's click (dragging the right wrist takes it)."""
    p, px = clicked(ch, prior)
    wrist = next(c for c in p.clicks() if c.point == "left_wrist")
    p.cset.remove(wrist.id)
    p.cset.add(
        Point2D(
            point={"joint": "lhand", "offset": [0.01, 0.0, 0.0]},
            target=tuple(px["left_wrist"]),
            camera="photo",
            id="det-left_wrist",
            source="detect",
        )
    )
    assert p.constraint_on("left_wrist") == "det-left_wrist"
    p.swap_sides()
    assert p.constraint_on("right_wrist") == "det-right_wrist"
    assert p.cset["det-right_wrist"].point["joint"] == "rhand"
    assert p.constraint_on("left_wrist") != "det-right_wrist"
    p.mirror_pose()
    assert p.constraint_on("left_wrist") == "det-left_wrist"


def test_choose_hypothesis(ch, prior):
    from core.annotate.background import search

    p, _ = clicked(ch, prior, seed=11)
    res = search(ch, prior, p.search_request())
    p.offer(p.search_request(), res)
    if len(p.hypotheses) < 2:
        pytest.skip("this pose has a single minimum")
    i = (p.hypothesis_index + 1) % len(p.hypotheses)
    assert p.choose_hypothesis(i) == i
    assert np.allclose(p.x, p.hypotheses[i].x)
    with pytest.raises(ConstraintError, match="no alternative"):
        p.choose_hypothesis(len(p.hypotheses))


def test_every_joint_is_named_in_words(ch):
    """The 3D view says which joint is selected: a word, never CMU's ``lhipjoint``."""
    from core.annotate.joints import joint_label

    labels = {j.name: joint_label(ch, j.name) for j in ch.joints}
    assert all(lab == "head" or lab != name for name, lab in labels.items()), labels
    assert labels["lhipjoint"] == "left pelvis side" and labels["rclavicle"] == "right collarbone"
    assert len(set(labels.values())) == len(labels)  # no two joints read the same
