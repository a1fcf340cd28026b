"""The parts of core.annotate's editing model apart from Posing: the undo history,
the consensus's anchor, the typed events (Posing's own behaviour: test_posing.py)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from core.annotate.anchor import ANCHOR_FADE_PX, ANCHOR_ID, Anchor, Grip, unanchored
from core.annotate.changes import Change
from core.annotate.posing import PHOTO, Posing
from core.annotate.undo import UndoStack
from core.body import kinematics as K
from core.body import mirror
from core.solve.constraints import Point2D

ROOT = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------------- undo
def test_undo_and_redo_go_back_and_forth_under_the_steps_label():
    h: UndoStack[str] = UndoStack()
    assert not h.can_undo() and h.undo("now") is None and h.undo_label() == ""
    h.push("first", "a")
    h.push("second", "b")
    assert len(h) == 2 and h.undo_label() == "second"
    assert h.undo("c") == "b" and h.undo_label() == "first" and h.can_redo()
    assert h.redo("b2") == "c" and h.undo_label() == "second" and not h.can_redo()
    assert h.undo("c2") == "b2"
    h.push("third", "b3")  # a new step: nothing to redo any more
    assert not h.can_redo() and h.redo("x") is None and h.undo_label() == "third"


def test_undo_keeps_only_the_newest_steps():
    h: UndoStack[int] = UndoStack(limit=3)
    for k in range(5):
        h.push(f"step {k}", k)
    assert len(h) == 3
    assert [h.undo(-1) for _ in range(4)] == [4, 3, 2, None]


def test_a_merged_step_keeps_the_state_before_the_run():
    h: UndoStack[str] = UndoStack()
    h.push("turn", "before the run")
    h.push("turn", "after one turn", merge=True)
    h.push("turn", "after two turns", merge=True)
    assert len(h) == 1 and h.undo("now") == "before the run"
    h.push("turn", "again", merge=True)  # the undone step came back to redo: cleared
    assert not h.can_redo() and len(h) == 1


def test_a_run_of_turns_is_one_undo_step_of_the_posing(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    x0 = p.x.copy()
    p.select_joint("left_shoulder")
    for _ in range(3):
        p.rotate_joint((0.0, 0.0, 1.0), 10.0)
    assert len(p.history) == 1 and p.undo_label() == "turn left shoulder"
    assert p.undo() and np.array_equal(p.x, x0) and not p.can_undo()


# ---------------------------------------------------------------------- anchor
def test_a_grip_frees_the_limb_up_to_the_torso(ch):
    wrist = ch.joint_index("lhand")
    free = {ch.names[k] for k in Grip((wrist,)).free_joints(ch)}
    assert {"lhand", "lwrist", "lradius", "lhumerus", "lclavicle"} <= free
    assert not free & {"thorax", "upperback", "root", "rhumerus", "lfemur", "head"}
    assert len(Grip((ch.joint_index("root"),)).free_joints(ch)) == len(ch.joints)
    assert Grip().free_joints(ch) == set()


def test_the_anchor_fades_beyond_its_distance(ch):
    assert Grip(moved_px=0.0).fade == 1.0
    assert Grip(moved_px=ANCHOR_FADE_PX).fade == 1.0
    assert Grip(moved_px=4 * ANCHOR_FADE_PX).fade == pytest.approx(4.0)


def test_the_anchor_pulls_every_joint_it_holds_at_its_faded_sigma(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    anchor = Anchor.of((K.joint_positions(ch, p.x), 0.02))
    grip = Grip((ch.joint_index("lhand"),), moved_px=2 * ANCHOR_FADE_PX)
    held = anchor.applied(p.cset, ch, grip)
    pulls = [c for c in held if c.id.startswith(ANCHOR_ID)]
    assert len(p.cset) == 0  # the user's set is left alone
    assert len(pulls) == len(ch.joints) - len(grip.free_joints(ch))
    assert [c.sigma for c in pulls] == pytest.approx([0.04] * len(pulls))
    assert len(unanchored(held)) == 0


def test_on_release_the_anchor_holds_what_moved(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    targets = K.joint_positions(ch, p.x) + [0.0, 0.0, 0.5]  # somewhere else
    anchor, x = Anchor(targets, 0.02), p.x
    grip = Grip((ch.joint_index("lhand"),))
    near = anchor.held(ch, x, grip)
    free = sorted(grip.free_joints(ch))
    kept = [k for k in range(len(ch.joints)) if k not in free]
    assert np.allclose(near.targets[free], K.joint_positions(ch, x)[free])
    assert np.array_equal(near.targets[kept], targets[kept]) and near.sigma == 0.02
    far = anchor.held(ch, x, Grip(grip.joints, moved_px=3 * ANCHOR_FADE_PX))
    assert np.allclose(far.targets, K.joint_positions(ch, x))  # the whole figure


def test_a_mirrored_anchor_mirrored_again_is_itself(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    x = p.x.copy()
    x[6:] += np.random.default_rng(1).normal(0.0, 0.1, x.size - 6)
    S, c0 = mirror.sagittal_reflection(ch, x)
    anchor = Anchor(K.joint_positions(ch, x), 0.02)
    once = anchor.mirrored(ch, S, c0)
    lw, rw = ch.joint_index("lhand"), ch.joint_index("rhand")
    assert np.allclose(once.targets[rw], S @ (anchor.targets[lw] - c0) + c0)
    assert np.allclose(once.mirrored(ch, S, c0).targets, anchor.targets)


def test_the_anchor_property_takes_a_pair_and_gives_a_tuple(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    targets = K.joint_positions(ch, p.x)
    p.anchor = (targets, 0.03)
    assert isinstance(p.anchor, Anchor)
    got, sigma = p.anchor  # a (targets, sigma) tuple, as SolveResult.anchor
    assert got is targets and sigma == 0.03
    p.anchor = None
    assert p.anchor is None


# ---------------------------------------------------------------------- events
def _emitted(path: Path) -> list[ast.expr]:
    """The arguments of every ``*.changed.emit(...)`` call in a module."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        f = node.func if isinstance(node, ast.Call) else None
        if (
            isinstance(f, ast.Attribute)
            and f.attr == "emit"
            and isinstance(f.value, ast.Attribute)
            and f.value.attr == "changed"
        ):
            out += node.args[:1]
    return out


def test_every_event_posing_emits_is_a_documented_change():
    # the session has events of its own (core.annotate.session); the rest of
    # core/annotate is the photo's model, whose events are Change's members
    files = [p for p in (ROOT / "core" / "annotate").glob("*.py") if p.name != "session.py"]
    args = [a for p in files for a in _emitted(p)]
    assert args
    names = set()
    for a in args:
        assert isinstance(a, ast.Attribute) and isinstance(a.value, ast.Name), ast.dump(a)
        assert a.value.id == "Change", ast.unparse(a)
        names.add(a.attr)
    assert names == {c.name for c in Change}  # every member emitted, none left over
    lines = (ROOT / "core" / "annotate" / "changes.py").read_text(encoding="utf-8").splitlines()
    for c in Change:  # each member has its comment saying when it is emitted
        at = next(i for i, line in enumerate(lines) if line.startswith(f"    {c.name} = "))
        assert lines[at - 1].lstrip().startswith("#:"), c.name


def test_listeners_hear_change_members_equal_to_their_old_strings(ch, prior):
    p = Posing.for_image(ch, prior, 960, 1280)
    heard = []
    p.changed.connect(heard.append)
    p.set_point2d("head", p.landmark_pixels()["head"])
    assert heard and all(isinstance(k, Change) for k in heard)
    assert Change.POSE in heard and "pose" in heard  # a StrEnum: old listeners still hear
    assert isinstance(p.cset[p.constraint_on("head")], Point2D)
    assert p.cset[p.constraint_on("head")].camera == PHOTO
