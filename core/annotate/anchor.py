"""The consensus's anchor: what keeps the figure where a search's consensus put it
while the user drags or turns one part of it.

The search's first answer is a consensus (``SolveOptions.consensus_temperature``): the
minimum of the user's energy plus a pull towards the mean of its hypotheses' joints
(``SolveResult.anchor``: targets (J, 3), sigma m), not a minimum of the user's energy.
A warm solve from it without that pull would settle the whole figure at the nearest
minimum on the first mouse move (1.6-2.1 cm, and 5-7.5 cm in one photo in ten:
docs/app.md), the limbs the user is not touching included. So while a consensus (or a
drag of it) is on screen, every warm solve of a drag, a turn or a mirror adds the pull
as a ``point3d`` per joint (:meth:`Anchor.applied`), except for the joints the user moves
(:class:`Grip`): a dragged click's limb, a turned joint's.

A far drag is followed: the pull's sigma grows with the drag's distance beyond
:data:`ANCHOR_FADE_PX` (:attr:`Grip.fade`). On release the anchor holds what the drag or
turn moved where it is now (:meth:`Anchor.held`), else the next press would pull it back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from core.annotate.joints import below
from core.body import kinematics as K
from core.body import mirror
from core.body.skeleton import Character
from core.solve.constraints import ConstraintSet, Point3D

#: The torso's joints, which a drag of a limb leaves anchored (:meth:`Grip.free_joints`).
TORSO_JOINTS = frozenset({"root", "lowerback", "upperback", "thorax"})
#: How far (px) a drag goes before its anchor gives way: beyond it the anchor's sigma
#: grows in proportion (twice as far, twice the sigma), so that a far reach is followed.
ANCHOR_FADE_PX = 20.0
#: The ids of an anchor's constraints (never in the user's set, only in solves' copies).
ANCHOR_ID = "anchor-"


@dataclass(frozen=True)
class Grip:
    """What the user moves by hand during an anchored solve: the joints a dragged
    click rides on or a turn turns (indices), and how far the drag has gone (px)."""

    joints: tuple[int, ...] = ()
    moved_px: float = 0.0

    @property
    def fade(self) -> float:
        """How much the anchor's sigma has grown: 1 until the drag is
        :data:`ANCHOR_FADE_PX` from where it began, then in proportion."""
        return max(1.0, self.moved_px / ANCHOR_FADE_PX)

    def free_joints(self, ch: Character) -> set[int]:
        """The joints the anchor leaves free: each gripped joint, the joints below it,
        and above it up to the torso (a dragged wrist frees the arm, the collarbone
        included; the pelvis frees all)."""
        free: set[int] = set()
        for j in self.joints:
            free |= {k for k in range(len(ch.joints)) if k == j or below(ch, k, j)}
            k = ch.joints[j].parent
            while k >= 0 and ch.joints[k].name not in TORSO_JOINTS:
                free.add(k)
                k = ch.joints[k].parent
        return free


class Anchor(NamedTuple):
    """A consensus's pull: a target per joint (J, 3) in metres and one sigma (m). A
    tuple, as ``SolveResult.anchor`` is (``targets, sigma = anchor``)."""

    targets: np.ndarray
    sigma: float

    @classmethod
    def of(cls, value: tuple[np.ndarray, float] | None) -> Anchor | None:
        """An anchor from a ``(targets, sigma)`` pair (``SolveResult.anchor``), or None."""
        if value is None or isinstance(value, Anchor):
            return value
        targets, sigma = value
        return cls(targets, sigma)

    def applied(self, cset: ConstraintSet, ch: Character, grip: Grip) -> ConstraintSet:
        """A copy of ``cset`` with the pull on every joint ``grip`` leaves held, at the
        sigma grown by the grip's fade."""
        free, sigma = grip.free_joints(ch), self.sigma * grip.fade
        held = cset.copy()
        held.extend(
            (
                Point3D(
                    point=name, target=tuple(map(float, target)), sigma=sigma, id=ANCHOR_ID + name
                )
                for k, (name, target) in enumerate(zip(ch.names, self.targets, strict=True))
                if k not in free
            ),
            derived=True,  # the program's own pulls, from a solved pose: not user input
        )
        return held

    def held(self, ch: Character, x: np.ndarray, grip: Grip) -> Anchor:
        """The anchor after a drag or turn lets go at pose ``x``: the joints it moved
        are held where they are now, and so is the whole figure after a drag that went
        far enough to fade the anchor (kept as they were, the targets would pull them
        back at full strength on the next press: tens of centimetres after a far drag).
        The rest keeps the consensus's targets, at whose balance it stays."""
        now = K.joint_positions(ch, x)
        targets = now if grip.fade > 1.0 else self.targets.copy()
        free = sorted(grip.free_joints(ch))
        targets[free] = now[free]
        return Anchor(targets, self.sigma)

    def mirrored(self, ch: Character, S: np.ndarray, c0: np.ndarray) -> Anchor:
        """The anchor of the mirrored consensus (reflection ``S`` about ``c0``,
        :func:`core.body.mirror.sagittal_reflection`): each joint's target goes to its
        mirror joint, reflected (without it, the solve after Mirror pose settled the
        sample 8.4 cm away)."""
        out = np.empty_like(self.targets)
        for k, name in enumerate(ch.names):
            m = ch.joint_index(mirror.mirror_joint_name(ch, name))
            out[m] = S @ (self.targets[k] - c0) + c0
        return Anchor(out, self.sigma)


def unanchored(cset: ConstraintSet) -> ConstraintSet:
    """``cset`` without an anchor's constraints (in place; returned)."""
    for c in list(cset):
        if c.id.startswith(ANCHOR_ID):
            cset.remove(c.id)
    return cset
