"""Posing one photo: the model behind the application's main window.

A :class:`Posing` holds what the user is working on for one photo (the constraint set
with its "photo" camera, the current pose, the alternative poses the depth search
found) and offers every action of the window as a method: drag a body point, add a
distance, a bone direction, a pin, a 3D point, sketch a limb or the spine, change a
sigma, undo, cycle the hypotheses, select and turn a joint, mirror the pose or a limb,
swap the photo's left and right, export BVH.  It is plain Python (no Qt): the window
calls these methods and redraws on :attr:`Posing.changed` (its events:
:class:`core.annotate.changes.Change`); tests call them directly.

Solving is incremental, as the paper's interface needs: every edit warm-starts the
solver from the pose on screen (a few milliseconds, ``posetrace bench solve``), so the
pose follows the mouse.  The thorough search (cold starts from the prior's component
means plus depth-flipped limbs, ``posetrace solve``'s default) takes longer; the window
runs :func:`core.annotate.background.search` in a separate process after an edit and
hands the result back through :meth:`Posing.offer`, which adopts it only if the
constraints did not change meanwhile and it is clearly better.

Its parts, each a module of its own: the undo history (:mod:`core.annotate.undo`), the
consensus's anchor during drags and turns (:mod:`core.annotate.anchor`), what mirroring
does to the constraints (:mod:`core.annotate.mirroring`), turning a joint
(:mod:`core.annotate.turning`), the search's alternatives (:mod:`core.annotate.hypotheses`),
the background solves and their requests (:mod:`core.annotate.background`), the clicks
and when they pin the figure down (:mod:`core.annotate.clicks`), joints' names
(:mod:`core.annotate.joints`), a new photo's camera and pose (:mod:`core.annotate.standing`)
and the events (:mod:`core.annotate.changes`). This module keeps the state and the
actions; it re-exports the names the window and the commands import from it.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from core.annotate import mirroring, placement
from core.annotate.anchor import Anchor, Grip
from core.annotate.background import DragRequest, SearchRequest, solve_or_say
from core.annotate.changes import Change
from core.annotate.clicks import (
    CLICK_SOURCES,
    PHOTO,
    clicks,
    clicks_by_landmark,
    determined,
    rivals,
    solved_status,
)
from core.annotate.hypotheses import alternatives, nearest, pose_distance, replaces
from core.annotate.joints import joint_label, joint_of
from core.annotate.reach import within_reach
from core.annotate.standing import default_camera, standing_pose
from core.annotate.turning import keep_turn, pelvis_held, turned_pose
from core.annotate.undo import Snapshot, UndoStack
from core.body import kinematics as K
from core.body import mirror
from core.body.names import bone_name, point_name, words
from core.body.proportions import Proportions, proportions_of, scaled_character
from core.body.skeleton import LANDMARKS, Character
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.solve import sketch as sk
from core.solve.click_sigma import search_energy
from core.solve.constraints import (
    Constraint,
    ConstraintSet,
    Distance2D,
    Distance3D,
    Orientation2D,
    Point2D,
    Point3D,
    resolve_point,
)
from core.solve.feedback import click_point_name, constraint_name, never_met, sketch_name
from core.solve.solver import SolveOptions, Solver, SolveResult
from core.util.events import Signal

__all__ = [
    "DRAG_ITERATIONS",
    "NEXT_LANDMARK",
    "PHOTO",
    "SAME_POSE_M",
    "SKETCH_END_SIGMA_PX",
    "Change",
    "DragRequest",
    "Posing",
    "SearchRequest",
    "default_camera",
    "determined",
    "pose_distance",
    "solved_status",
    "standing_pose",
]

#: Limb sketches pin their ends by default: measured clearly better than the paper's
#: orientation-only limbs (``posetrace eval --sketch``: MFA 6.57 vs 8.28 cm).
SKETCH_END_SIGMA_PX = 4.0

#: Along each limb, the landmark a bone-direction drag from a landmark points to.
NEXT_LANDMARK: dict[str, str] = {
    "pelvis": "chest",
    "chest": "neck_base",
    "neck_base": "neck",
    "neck": "head",
    "head": "head_top",
    **{
        f"{s}_{a}": f"{s}_{b}"
        for s in ("left", "right")
        for a, b in (
            ("shoulder", "elbow"),
            ("elbow", "wrist"),
            ("wrist", "hand"),
            ("hip", "knee"),
            ("knee", "ankle"),
            ("ankle", "toe"),
        )
    },
}

#: LM iterations per mouse move while dragging: with 8 the dragged point stays as near
#: the mouse as with 20 (``posetrace bench drag``'s ``tracking_px``: the next move
#: continues from this pose) at about half the time per move; release solves in full.
DRAG_ITERATIONS = 8

#: Joints this close (mean, metres) are the same pose (a pose read back from a file).
SAME_POSE_M = 1e-4

#: A drag beyond its limb's reach (core.annotate.reach) pulls as a Cauchy loss of this
#: scale (in its sigmas): at most as hard as a click this many sigmas off, so the limb
#: stretches towards the mouse and the rest of the body stays where its clicks hold it.
FAR_PULL_SIGMAS = 10.0

#: The undo step of browsing the alternatives (Tab, a thumbnail's click).
BROWSE_LABEL = "alternative pose"


@dataclass
class _Drag:
    """A drag in progress: what is dragged, from where, and its undo step."""

    name: str  # the landmark (or, for a click on no landmark, its id)
    cid: str  # the click's constraint
    start: np.ndarray  # where the drag began (px)
    before: Snapshot  # the state before it: the whole drag is one undo step
    #: the target is beyond the limb's reach (core.annotate.reach): its pull is bounded
    far: bool = False


class Posing:
    """The editing model of one photo (see the module docstring)."""

    def __init__(
        self,
        ch: Character,
        prior: Any,
        cset: ConstraintSet,
        x: np.ndarray | None = None,
        options: SolveOptions | None = None,
    ) -> None:
        if PHOTO not in cset.cameras:
            raise ConstraintError(f"the constraint set has no {PHOTO!r} camera")
        sk.rederive_sketches(cset)  # hand-written or older sketches get their constraints
        self._standard = ch  # the character the figure's proportions scale
        self._figure: tuple[Any, Character, dict] | None = None
        self.prior = prior
        self.options = options or SolveOptions()
        self.solver = Solver(ch, prior, self.options)
        self.cset = cset
        self.x = self._checked_pose(x) if x is not None else self.standing_pose()
        self.result: SolveResult | None = None
        self.hypotheses: list[SolveResult] = []
        self.hypothesis_index = 0
        #: bumped on every edit that changes what a solve would return
        self.edits = 0
        #: emit(kind), kind a :class:`~core.annotate.changes.Change`
        self.changed = Signal()
        #: what Undo and Redo go back and forth to (one step per edit, drag, browse, reset)
        self.history: UndoStack[Snapshot] = UndoStack()
        self._drag: _Drag | None = None
        self._drags = 0  # drags begun (DragRequest.drag)
        #: LM iterations per mouse move (``posetrace bench drag`` lifts it for a baseline)
        self.drag_iterations = DRAG_ITERATIONS
        self._token = next(_TOKENS)
        #: the joint the user turns (a CMU joint name), see :meth:`select_joint`
        self.selected: str | None = None
        self._turning: tuple[str, int] | None = None  # (joint, edits) of the last turn
        #: the consensus on screen's pull, kept in the warm solves of drags, turns and
        #: mirrors until another edit, another pose or the next search (_anchored)
        self._anchor: Anchor | None = None
        self._turned: str | None = None  # the joint a turn's solve leaves free
        self._browsing = -1  # the edit count when the alternatives were last browsed
        self._moving = False  # solving one mouse move of a drag (solve_move)
        self._searched = -1  # the edit count whose alternatives an undo brought back
        self._dragged: str | None = None  # the click of the last drag (until another edit)
        #: what the last drag's release says when its target was beyond the limb's reach
        self.reach_note: str | None = None

    @property
    def token(self) -> int:
        """This posing's identity for its background searches: an answer whose request
        carries another token was asked by another photo (or a posing since replaced)."""
        return self._token

    @property
    def anchor(self) -> Anchor | None:
        """The consensus on screen's pull (targets (J, 3), sigma m), or None: what keeps
        the rest of the figure where the consensus put it during drags and turns. Set it
        to an :class:`~core.annotate.anchor.Anchor`, a ``(targets, sigma)`` pair or None."""
        return self._anchor

    @anchor.setter
    def anchor(self, value: tuple[np.ndarray, float] | None) -> None:
        self._anchor = Anchor.of(value)

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_image(cls, ch: Character, prior: Any, width: int, height: int, **kw: Any) -> Posing:
        """A new photo: its default camera (focal = diagonal, framing a standing person)
        and the character standing in front of it."""
        cset = ConstraintSet(ch, {PHOTO: default_camera(ch, width, height)})
        return cls(ch, prior, cset, standing_pose(ch, prior), **kw)

    def standing_pose(self) -> np.ndarray:
        return standing_pose(self.character, self.prior)

    @property
    def camera(self) -> PinholeCamera:
        return self.cset.cameras[PHOTO]

    @property
    def character(self) -> Character:
        """The figure on this photo: the character scaled by the photo's proportions
        (``cset.proportions``; fitted ones after a solve with Fit proportions). Views
        and exports take their geometry from here."""
        return self._figure_parts()[1]

    @property
    def _points(self) -> dict[str, K.PointSet]:
        return self._figure_parts()[2]

    def _figure_parts(self) -> tuple[Any, Character, dict, K.PointSet]:
        p = self.cset.proportions
        if self._figure is None or self._figure[0] is not p:
            ch = scaled_character(self._standard, p) if p is not None else self._standard
            every = K.compile_points(ch, list(LANDMARKS))  # all at once: one FK, one projection
            self._figure = (p, ch, {n: K.compile_points(ch, [n]) for n in LANDMARKS}, every)
        return self._figure

    @property
    def proportions(self) -> Proportions:
        """The photo's proportions (the standard adult's when none were set)."""
        return self.cset.proportions or proportions_of(self._standard)

    # ------------------------------------------------------------------ queries
    def joint_positions(self, x: np.ndarray | None = None) -> np.ndarray:
        return K.joint_positions(self.character, self.x if x is None else x)

    def landmark_position(self, name: str, x: np.ndarray | None = None) -> np.ndarray:
        pts = self._points.get(name)
        if pts is None:
            raise ConstraintError(f"unknown body point {name!r}")
        return K.point_positions(self.character, self.x if x is None else x, pts)[0]

    def landmark_pixels(self, x: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Every landmark's pixel in the photo for pose ``x`` (default: on screen)."""
        xv = self.x if x is None else x
        every = self._figure_parts()[3]
        uv = self.camera.project(K.point_positions(self.character, xv, every))
        return dict(zip(LANDMARKS, uv, strict=True))

    def pick(self, pixel: Sequence[float], radius: float) -> str | None:
        """The landmark nearest ``pixel`` within ``radius`` pixels, or None.  A landmark
        with a 2D target is also picked at its target (where the user left it)."""
        p = np.asarray(pixel, dtype=float)
        best, dist = None, float(radius)
        places = list(self.landmark_pixels().items())
        places += [(n, np.asarray(c.target)) for n, c in clicks_by_landmark(self.cset).items()]
        for name, uv in places:
            d = float(np.linalg.norm(uv - p))
            if d <= dist and name in LANDMARKS:
                best, dist = name, d
        return best

    def clicks(self) -> list[Point2D]:
        """Every 2D click on the photo (user's and keypoints, any body point)."""
        return clicks(self.cset)

    def point_pixel(self, point: Any) -> np.ndarray:
        """Where any body point (a landmark, a joint, or joint + offset) is in the photo."""
        bp = resolve_point(self.character, point, "body point")
        pos = K.point_positions(self.character, self.x, K.compile_points(self.character, [bp]))[0]
        return self.camera.project(pos)

    def pixel_distance(self, a: str, b: str) -> float:
        """The distance of two body points in the photo, for the pose on screen."""
        px = self.landmark_pixels()
        return float(np.linalg.norm(px[a] - px[b]))

    def constraint_on(self, landmark: str) -> str | None:
        c = clicks_by_landmark(self.cset).get(landmark)
        return c.id if c else None

    def _named(self, point: Any) -> str:
        """A body point's name (:func:`core.body.names.point_name`)."""
        return point_name(self.character, point)

    def _dragged_name(self, cid: str) -> str:
        """The body point a click is on, named (a detector's by its keypoint)."""
        c = self.cset[cid]
        return click_point_name(self.character, c) if isinstance(c, Point2D) else c.label

    def _click_name(self, cid: str) -> str:
        """A constraint's name (:func:`core.solve.feedback.constraint_name`), as the
        constraint list has it."""
        c = self.cset[cid]
        kinds = {r.get("id"): r.get("kind") for r in self.cset.sketches}
        return constraint_name(self.character, c, kinds.get(c.source))

    @property
    def energy(self) -> float | None:
        return None if self.result is None else self.result.energy

    # ------------------------------------------------------------------ undo
    def _snapshot(self) -> Snapshot:
        return Snapshot(self.cset.to_dict(), self.x.copy(), self._anchor)

    def _restore(self, st: Snapshot, browsed: bool = False) -> None:
        # the alternatives belong to the constraints: undoing a pick among them (Tab,
        # ``browsed``: its fitted proportions come and go with each pose) or anything
        # else that left the constraints as they are keeps them
        same = browsed or st.constraints == self.cset.to_dict()
        keep = self.hypotheses if same else []
        self.cset = ConstraintSet.from_dict(st.constraints, self._standard, "undo")
        self.x = st.x.copy()
        self._anchor = st.anchor
        self._dragged = None
        self._touched()
        self.result = None
        if keep:  # they are this state's search's: no search again (it moved the pose)
            self.hypotheses = keep
            self.hypothesis_index = nearest(self.character, keep, self.x)
            self._searched = self.edits
            shown = keep[self.hypothesis_index]
            if pose_distance(self.character, shown.x, self.x) < SAME_POSE_M:
                self.result = shown  # its energy is said again
        self.changed.emit(Change.CONSTRAINTS)
        self.changed.emit(Change.POSE)
        if keep:
            self.changed.emit(Change.HYPOTHESES)

    def can_undo(self) -> bool:
        return self.history.can_undo()

    def can_redo(self) -> bool:
        return self.history.can_redo()

    def undo_label(self) -> str:
        return self.history.undo_label()

    def undo(self) -> bool:
        if not self.history.can_undo() or self._drag is not None:  # not during a drag
            return False
        browsed = self.history.undo_label() == BROWSE_LABEL
        self._restore(self.history.undo(self._snapshot()), browsed)
        return True

    def redo(self) -> bool:
        if not self.history.can_redo() or self._drag is not None:
            return False
        browsed = self.history.redo_label() == BROWSE_LABEL
        self._restore(self.history.redo(self._snapshot()), browsed)
        return True

    def _edit(self, label: str, fn, *, solve: bool = True, merge: bool = False):
        """Run one edit with undo (``merge``: as part of the last step); a failing edit
        leaves everything as it was."""
        before = self._snapshot()
        result = self.result
        self._anchor = None  # the edit is the user's: the figure settles where it asks
        self._dragged = None
        try:
            out = fn()
            if solve:
                self.solve()
        except Exception:
            self.cset = ConstraintSet.from_dict(before.constraints, self._standard, "undo")
            self.x, self.result, self._anchor = before.x, result, before.anchor
            self.changed.emit(Change.CONSTRAINTS)
            self.changed.emit(Change.POSE)
            raise
        self.history.push(label, before, merge=merge)
        self._touched()
        self.changed.emit(Change.CONSTRAINTS)
        self.changed.emit(Change.HISTORY)
        return out

    def _touched(self) -> None:
        self.edits += 1
        self.hypotheses = []
        self.hypothesis_index = 0

    # ------------------------------------------------------------------ edits
    def set_point2d(self, landmark: str, pixel: Sequence[float], sigma: float | None = None) -> str:
        """Put ``landmark`` at ``pixel`` (adds the constraint or moves its target)."""
        cid = self.constraint_on(landmark)

        def do() -> str:
            if cid is None:
                return self.cset.add(
                    Point2D(point=landmark, target=tuple(pixel), camera=PHOTO, sigma=sigma)
                )
            fields: dict[str, Any] = {"target": tuple(pixel)}
            if sigma is not None:
                fields["sigma"] = sigma
            self.cset.update(cid, **fields)
            return cid

        return self._edit(f"move {self._named(landmark)}", do)

    def begin_drag(self, landmark: str | None = None, *, click: str | None = None) -> None:
        """Start dragging a body point (``landmark``), or an existing click by its id
        (``click``: e.g. a detector's neck, on a point that is no landmark); one undo
        step for the whole drag.  The dragged click is the user's and in use: a
        detector's keypoint (an unsure one Detect left off included) becomes the user's
        click, and the machine's points that stand for the same part (a detector's
        nose for the head: :func:`core.annotate.clicks.rivals`) go."""
        if self._drag is not None:
            self.end_drag()
        if click is not None:
            c = self.cset[click]
            if not isinstance(c, Point2D) or c.source not in CLICK_SOURCES:
                raise ConstraintError(f"{c.label}: not a click on the photo")
            cid, name = click, c.point if isinstance(c.point, str) else click
        elif landmark in LANDMARKS:
            cid, name = self.constraint_on(landmark), landmark
        else:
            raise ConstraintError(f"unknown body point {landmark!r}")
        before = self._snapshot()
        edited = False
        if cid is None:
            uv = self.landmark_pixels()[landmark]
            cid = self.cset.add(Point2D(point=landmark, target=tuple(uv), camera=PHOTO))
            edited = True
        elif self.cset[cid].source is not None:  # a detector keypoint the user corrects
            # it becomes the user's click, on the landmark the user sees (a detector's
            # point may sit a few cm off it: core.photo.detect.MAPPING), and in use: an
            # unsure one Detect left off is what the user drags into place
            point = name if name in LANDMARKS else self.cset[cid].point
            self.cset.update(cid, source=None, sigma=None, point=point, enabled=True)
            edited = True
        elif not self.cset[cid].enabled:  # a click the user switched off, dragged again
            self.cset.update(cid, enabled=True)
            edited = True
        if name in LANDMARKS:  # the user's click replaces the machine's for that part
            for other in rivals(self.cset, name, keep=cid):
                self.cset.remove(other)
                edited = True
        if edited:
            self._touched()
            self.changed.emit(Change.CONSTRAINTS)
        start = np.asarray(self.cset[cid].target, dtype=float).copy()
        self._drag = _Drag(name, cid, start, before)
        self._drags += 1

    def pick_click(self, pixel: Sequence[float], radius: float) -> str | None:
        """The id of the click on a non-landmark point (a detector's neck or nose) whose
        target is nearest ``pixel`` within ``radius``; landmarks are :meth:`pick`'s."""
        p = np.asarray(pixel, dtype=float)
        best, dist = None, float(radius)
        for c in self.clicks():
            if isinstance(c.point, str) and c.point in LANDMARKS:
                continue
            d = float(np.linalg.norm(np.asarray(c.target) - p))
            if d <= dist:
                best, dist = c.id, d
        return best

    def drag_to(self, pixel: Sequence[float], solve: bool = True) -> SolveResult | None:
        """Move the dragged point's target to ``pixel`` (kept on the photo and, once the
        figure is pinned down, within its limb's reach:
        :func:`core.annotate.reach.within_reach`) and warm-solve: the pose follows the
        mouse.
        ``solve=False`` only moves the target (the window solves the move in its drag
        process: :meth:`drag_request`, :meth:`offer_drag`)."""
        if self._drag is None:
            raise ConstraintError("no drag in progress (call begin_drag first)")
        c = self.cset[self._drag.cid]
        target, self._drag.far = within_reach(  # on the photo; within reach, or bounded
            self.character,
            self.camera,
            self._drag.before.x,  # the reach of where the limb hung when the drag began
            resolve_point(self.character, c.point, c.label),
            np.asarray(pixel, dtype=float),
            determined(self.cset),
        )
        self.cset.update(self._drag.cid, target=tuple(map(float, target)))
        self._touched()
        self.changed.emit(Change.DRAG)
        return self.solve_move() if solve else None

    def solve_move(self) -> SolveResult | None:
        """Warm-solve the drag as it is, with :meth:`drag_options` (one mouse move)."""
        if self._drag is None:
            raise ConstraintError("no drag in progress (call begin_drag first)")
        full = self.solver.options
        self.solver.options = self.drag_options()
        self._moving = True  # one move: the figure's depth kept as it is
        try:
            return self.solve()
        finally:
            self.solver.options = full
            self._moving = False

    def drag_options(self) -> SolveOptions:
        """The solver's options for one mouse move: a bounded step (the next move
        continues from this pose, and a target dragged out of reach would otherwise
        cost the full iteration cap each time: ``posetrace bench drag``), the
        proportions as they are (refitted on release, which also solves in full)."""
        full = self.solver.options
        return replace(
            full,
            max_iterations=min(self.drag_iterations, full.max_iterations),
            fit_proportions=False,
        )

    def drag_request(self) -> DragRequest | None:
        """A snapshot of the drag as it is now for
        :func:`core.annotate.background.drag_solve` (None: no drag, or nothing to solve)."""
        if self._drag is None or not self.cset.enabled():
            return None
        cset = self._solve_set()
        return DragRequest(
            cset.to_dict(),
            self.x.copy(),
            self.drag_options(),
            self._token,
            self._drags,
            cset is not self.cset,
        )

    def offer_drag(self, request: DragRequest, result: SolveResult) -> bool:
        """Take a drag solve computed for ``request`` if it is still this drag and the
        pose on screen is still the one it started from (an undo, a Tab or a later
        answer moved it otherwise); returns whether it was taken."""
        if (
            self._drag is None
            or request.owner != self._token
            or request.drag != self._drags
            or not np.array_equal(request.x, self.x)
        ):
            return False
        self._adopt(result)  # (an anchored one was scored on the user's set there)
        return True

    def end_drag(self) -> None:
        drag = self._drag
        if drag is None:
            return
        self.reach_note = None
        try:
            self.solve()  # the whole iteration budget, once
            if drag.far:  # out of reach: the click stays where the limb got to
                drag.far = False
                self.reach_note = (
                    f"the {self._dragged_name(drag.cid)} went as far as its limb reaches: its "
                    "click is where it got to, not under the mouse (core.annotate.reach)"
                )
                c = self.cset[drag.cid]
                self.cset.update(drag.cid, target=tuple(map(float, self.point_pixel(c.point))))
                self.solve()
            self._hold_anchor()
        finally:  # the drag ends whatever the solver did; its undo step is kept
            self.history.push(f"drag {self._dragged_name(drag.cid)}", drag.before)
            self._drag = None
            self._dragged = drag.cid
            self.changed.emit(Change.CONSTRAINTS)
            self.changed.emit(Change.HISTORY)

    @property
    def dragging(self) -> str | None:
        return self._drag.name if self._drag else None

    def add_distance2d(self, a: str, b: str, pixels: float | None = None) -> str:
        """Keep the image distance between two body points (default: as it is now)."""
        if pixels is None:
            pixels = self.pixel_distance(a, b)
        return self._edit(
            f"distance {self._named(a)} – {self._named(b)}",
            lambda: self.cset.add(Distance2D(a=a, b=b, distance=pixels, camera=PHOTO)),
        )

    def add_distance3d(self, a: str, b: str, metres: float | None = None) -> str:
        """Keep the 3D distance between two body points (default: as it is now)."""
        if metres is None:
            metres = float(np.linalg.norm(self.landmark_position(a) - self.landmark_position(b)))
        return self._edit(
            f"3D distance {self._named(a)} – {self._named(b)}",
            lambda: self.cset.add(Distance3D(a=a, b=b, distance=metres)),
        )

    def add_direction(self, a: str, start: Sequence[float], end: Sequence[float]) -> str:
        """The bone from landmark ``a`` to the next one along the limb should point from
        pixel ``start`` to pixel ``end`` (a drag along the bone in the photo)."""
        b = NEXT_LANDMARK.get(a)
        if b is None:
            raise ConstraintError(f"the {self._named(a)} starts no bone to give a direction to")
        d = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
        c = Orientation2D(a=a, b=b, direction=tuple(d), camera=PHOTO)
        why = never_met(self.character, c)  # refused now, not left to fight the clicks
        if why:
            raise ConstraintError(f"{bone_name(self.character, a, b)} direction: {why}")
        return self._edit(f"{bone_name(self.character, a, b)} direction", lambda: self.cset.add(c))

    def pin(self, landmark: str) -> str:
        """Keep a body point where it is in 3D (the paper's fixed constraint)."""
        return self._edit(
            f"pin {self._named(landmark)}", lambda: self.cset.add_fixed(landmark, self.x)
        )

    def add_point3d(self, landmark: str, target: Sequence[float]) -> str:
        return self._edit(
            f"3D point {self._named(landmark)}",
            lambda: self.cset.add(Point3D(point=landmark, target=tuple(target))),
        )

    def sketch_limb(self, stroke: Any, limb: str | None = None) -> str:
        """A limb stroke (root end first or not: the pose on screen decides); the limb
        is inferred from the pose when ``limb`` is None."""
        unposed = not self.cset.enabled()  # a fresh photo: the figure is not placed yet
        return self._edit(
            "sketch limb",
            lambda: sk.add_limb_sketch(
                self.cset,
                stroke,
                PHOTO,
                limb,
                x=self.x,
                end_sigma_px=SKETCH_END_SIGMA_PX,
                unposed=unposed,
            ),
        )

    def guess_limb(self, stroke: Any) -> str | None:
        """The limb a stroke is, from the pose on screen (the limb whose shoulder or hip
        is nearest one of its ends); None when it is far from every limb (a fresh
        photo whose figure is elsewhere: the window then asks)."""
        from core.errors import SketchError

        try:
            return sk.infer_limb(self.character, self.camera, stroke, self.x)
        except SketchError:
            return None

    def sketch_spine(self, curve: Any) -> str:
        return self._edit(
            "sketch spine", lambda: sk.add_spine_sketch(self.cset, curve, PHOTO, self.x)
        )

    def set_sketch_limb(self, sketch_id: str, limb: str) -> str:
        """Re-assign a limb sketch to another limb (when the inference picked wrong)."""

        def do() -> str:
            rec = sk.get_sketch(self.cset, sketch_id)
            if rec.get("kind") != "limb":
                raise ConstraintError(f"sketch {sketch_id!r} is not a limb sketch")
            return mirroring.sketch_as_limb(self.cset, rec, limb, self.x)

        return self._edit(f"the sketch as the {words(limb)}", do)

    def remove(self, cid: str) -> None:
        """Remove a constraint; a sketch's constraint removes the whole sketch."""
        c = self.cset[cid]
        if c.source is not None and any(r.get("id") == c.source for r in self.cset.sketches):
            self._edit(
                f"remove {sketch_name(sk.get_sketch(self.cset, c.source))}",
                lambda: sk.remove_sketch(self.cset, c.source),
            )
        else:
            self._edit(f"remove {self._click_name(cid)}", lambda: self.cset.remove(cid))

    def set_sigma(self, cid: str, sigma: float) -> Constraint:
        return self._edit(
            f"sigma of {self._click_name(cid)}", lambda: self.cset.update(cid, sigma=sigma)
        )

    def set_enabled(self, cid: str, enabled: bool) -> Constraint:
        what = f"{'enable' if enabled else 'disable'} {self._click_name(cid)}"
        return self._edit(what, lambda: self.cset.update(cid, enabled=enabled))

    def set_prior_weight(self, w: float) -> None:
        self._edit("prior weight", lambda: self.cset.set_prior_weight(w))

    def set_focal(self, focal: float) -> None:
        """Change the photo's focal length (pixels); the pose is solved again."""

        def do() -> None:
            self.cset.set_camera(PHOTO, self.camera.with_focal(focal))

        self._edit("focal length", do)
        self.changed.emit(Change.CAMERA)

    def clear(self) -> None:
        """Remove every constraint; the figure stands again where a new photo has it
        (what was left by the clicks could be anywhere, off the photo included). One
        undoable step, the pose with it."""

        def do() -> None:
            self.cset.clear()
            self.x = self.standing_pose()

        self._edit("clear", do, solve=False)
        self.result = None
        self.changed.emit(Change.POSE)

    def reset_pose(self) -> None:
        """Back to the standing pose (the constraints stay)."""
        self.history.push("reset pose", self._snapshot())
        self.x = self.standing_pose()
        self._anchor = None
        self._touched()
        self.result = None
        self.changed.emit(Change.POSE)

    # ------------------------------------------------------------------ solving
    def solve(self, cold: bool = False) -> SolveResult | None:
        """Warm-start from the pose on screen (``cold``: a multi-start from the prior's
        component means instead); None when there is nothing to solve for.  The search
        that also tries cold starts and depth flips is
        :func:`core.annotate.background.search`, in the background: a cold multi-start
        here took 98-188 ms per edit (14 clicks)."""
        if not self.cset.enabled():
            self.result = None
            return None
        if cold:
            self._anchor = None  # a pose from scratch is no longer the consensus
        cset = self._solve_set(cold)
        held = not determined(self.cset)
        full = self.solver.options
        if held:  # the figure's size is held with its placement
            self.solver.options = replace(full, fit_proportions=False)
        try:
            res = solve_or_say(self.solver, cset, None if cold else self.x)
            if held and not self._moving:  # an edit: the depth its points agree on
                res = self._refit_depth(res, cold)
        finally:
            self.solver.options = full
        if cset is not self.cset:
            res = self._scored(res)
        self._adopt(res)
        return res

    def _refit_depth(self, res: SolveResult, cold: bool) -> SolveResult:
        """After an edit's solve on too few points: the figure moved to the depth at
        which it best meets them (:func:`core.annotate.placement.fitted_depth`) and
        solved again there, when that is more than 1% away (a sketched leg 8% longer
        than the standing figure's was met 11 px short at both ends)."""
        ch, cam = self.character, self.camera
        z = float((cam.R @ K.joint_positions(ch, res.x)[0] + cam.t)[2])
        depth = placement.fitted_depth(ch, self.cset, PHOTO, res.x, self.standing_pose())
        if abs(depth - z) <= 0.01 * z:
            return res
        self.x = placement.placed(ch, self.cset, res.x, self.standing_pose(), PHOTO, depth)
        return solve_or_say(self.solver, self._solve_set(cold), self.x)

    def _solve_set(self, cold: bool = False) -> ConstraintSet:
        """The set a solve uses: the user's own; while a consensus is on screen (warm),
        a copy with its anchor (:meth:`_anchored`); while the clicks do not pin the
        figure down, a copy with its depth and orientation held
        (:func:`core.annotate.placement.held`, which says why), the pose on screen
        first placed where they hold it (:func:`core.annotate.placement.placed`)."""
        cset = self.cset if cold else self._anchored()
        if self._drag is not None and self._drag.far:  # out of reach: a bounded pull
            cset = cset.copy() if cset is self.cset else cset
            cset.update(self._drag.cid, loss="cauchy", loss_scale=FAR_PULL_SIGMAS)
        if determined(self.cset):
            return cset
        x = placement.placed(self.character, self.cset, self.x, self.standing_pose(), PHOTO)
        if not np.array_equal(x, self.x):  # the figure stands where it is held
            self.x = x
            self.changed.emit(Change.POSE)
        return placement.held(self.character, cset, self.x, PHOTO)

    def _grip(self) -> Grip:
        """What the user moves by hand now: the dragged click's joint and how far the
        drag went, the turned joint (a turn may come during a drag)."""
        ch, joints, moved = self.character, [], 0.0
        if self._drag is not None:  # the joint the dragged click's point rides on
            c = self.cset[self._drag.cid]
            joints.append(resolve_point(ch, c.point, c.label).joint)
            moved = float(np.linalg.norm(np.asarray(c.target) - self._drag.start))
        if self._turned is not None:
            joints.append(ch.joint_index(self._turned))
        return Grip(tuple(joints), moved)

    def _anchored(self) -> ConstraintSet:
        """The set a warm solve uses: the user's own, or, while a consensus answer (or a
        drag of it) is on screen, a copy with its pull outside the dragged or turned
        limb (:meth:`core.annotate.anchor.Anchor.applied`, which says why)."""
        if self._anchor is None:
            return self.cset
        return self._anchor.applied(self.cset, self.character, self._grip())

    def _hold_anchor(self) -> None:
        """After an anchored drag or turn, before it lets go: the anchor holds what it
        moved where it is now (:meth:`core.annotate.anchor.Anchor.held`)."""
        if self._anchor is not None:
            self._anchor = self._anchor.held(self.character, self.x, self._grip())

    def _solve_turned(self, anchor: Anchor | None, joint: str) -> None:
        """The solve of a turn or a limb's mirror: with ``anchor`` (the consensus's, which
        the edit cleared) outside ``joint``'s limb, then held where the limb now is."""
        self._anchor, self._turned = anchor, joint
        try:
            self._solve_held()
            self._hold_anchor()
        finally:
            self._turned = None

    def _scored(self, res: SolveResult) -> SolveResult:
        """``res`` with the energy of the user's own set (an anchored solve's includes
        the anchor)."""
        energy, terms = self.solver.energy(self.cset, res.x, res.proportions)
        return replace(res, energy=energy, energies=terms)

    def _adopt(self, res: SolveResult) -> None:
        self.x = res.x.copy()
        self.result = res
        self._take_proportions(res)
        self.changed.emit(Change.POSE)

    def _take_proportions(self, res: SolveResult) -> None:
        """A pose is for its figure: fitted proportions come with it (the user's Fit
        proportions choice stays)."""
        p, mine = res.proportions, self.cset.proportions
        if p is None or mine is None or p.key() == mine.key():
            return
        self.cset.set_proportions(p.with_fit(mine.fit))
        self.changed.emit(Change.PROPORTIONS)

    # ------------------------------------------------------------------ proportions
    def set_proportions(self, p: Proportions | None) -> None:
        """Another preset, scales or Fit proportions choice for this photo (undoable);
        the pose is solved again on the new figure."""
        if p is not None and not isinstance(p, Proportions):
            raise ConstraintError("proportions: expected Proportions or None")

        def do() -> None:
            self.cset.set_proportions(p)

        self._edit("proportions", do, solve=bool(self.cset.enabled()))
        self.changed.emit(Change.PROPORTIONS)

    def set_preset(self, name: str) -> None:
        """The photo's figure from a preset (its scales and its Fit proportions default)."""
        self.set_proportions(Proportions.from_preset(name))

    def set_fit_proportions(self, fit: bool) -> None:
        """Fit proportions on or off for this photo (on: solved with the pose)."""
        self.set_proportions(self.proportions.with_fit(bool(fit)))

    def fit_proportions(self) -> SolveResult | None:
        """Fit the proportions with the pose now, once (whatever the Fit proportions
        choice); undoable."""
        if not self.cset.enabled():
            return None
        keep = self.proportions

        def do() -> None:
            self.cset.set_proportions(keep.with_fit(True))
            self.solve()
            if self.cset.proportions is not None:
                self.cset.set_proportions(self.cset.proportions.with_fit(keep.fit))

        self._edit("fit proportions", do, solve=False)
        self.changed.emit(Change.PROPORTIONS)
        return self.result

    def determined(self) -> bool:
        """Whether the constraints pin the figure down enough for a search from the
        prior's component means to make sense: with one or two clicks the root's depth
        and most joints are free, and a cold start would put the figure anywhere along
        the rays (a jump the user did not ask for)."""
        return determined(self.cset)

    def solved_status(self) -> str:
        """The session status this photo's pose earns (:func:`solved_status`)."""
        return solved_status(self.cset)

    def search_request(
        self, hypotheses: int = 3, starts: int = 10, max_seconds: float = 5.0, adopt: bool = True
    ) -> SearchRequest | None:
        """A snapshot for the thorough search (:func:`core.annotate.background.search`),
        None if there is nothing to solve, too little to search with
        (:meth:`determined`), or the alternatives are this state's already (an undone
        Tab)."""
        if not self.cset.enabled() or not self.determined() or self._searched == self.edits:
            return None
        return SearchRequest(
            self.cset.to_dict(),
            self.x.copy(),
            self.edits,
            self._token,
            hypotheses,
            starts,
            max_seconds,
            adopt,
            # after a drag the user's click is where the user put it: the search keeps
            # the clicks at their own sigma (the person's misfit left a far-dragged ankle
            # 17 px from its click, energy 22 -> 154)
            misfit=self._dragged is None,
        )

    def offer(self, request: SearchRequest, result: SolveResult) -> bool:
        """Take a search result computed for ``request``: keep its hypotheses for
        cycling, and put its first answer on screen: a minimum when it is clearly lower in
        energy than the pose there, a consensus unless the pose there is clearly lower
        than the consensus's minimum.  Stale results (the user edited since) are
        dropped.  Returns whether the result was taken."""
        if request.owner != self._token or request.version != self.edits:
            return False
        hyps = result.hypotheses or [result]
        here, terms = self.solver.energy(self.cset, self.x)
        best = hyps[0]
        # a consensus is ranked against the pose on screen in the energy its search ranked by
        ranked = search_energy(self.solver, self.cset, self.x, best) if best.minimum else here
        if request.adopt and replaces(best, ranked if best.minimum else here):
            self._adopt(replace(best, hypotheses=[]))
            self._anchor = Anchor.of(best.anchor)
            here, terms = best.energy, best.energies
        elif self._anchor is None and best.anchor is not None:
            # the pose on screen is this consensus already (a session saved with it,
            # reopened; a photo solved in a batch): it gets its anchor back
            if pose_distance(self.character, best.x, self.x) < SAME_POSE_M:
                self._anchor = Anchor.of(best.anchor)
        ch, shown = self.character, self.result
        self.hypotheses = alternatives(
            ch, hyps, self.x, shown, here, terms, self.options.distinct_mpjpe
        )
        self.hypothesis_index = nearest(ch, self.hypotheses, self.x)
        self.changed.emit(Change.HYPOTHESES)
        return True

    def cycle_hypothesis(self, step: int = 1) -> int:
        """Show the next (or previous) alternative pose; returns its index. A run of
        them (no edit between) is one undo step."""
        if len(self.hypotheses) < 2:
            return self.hypothesis_index
        self.hypothesis_index = (self.hypothesis_index + step) % len(self.hypotheses)
        # browsing is one undo step: Tabs with no edit between them continue it, so
        # Undo goes back to the pose before the first, then takes back the last edit
        again = self._browsing == self.edits and self.history.undo_label() == BROWSE_LABEL
        self.history.push(BROWSE_LABEL, self._snapshot(), merge=again)
        self._browsing = self.edits
        h = self.hypotheses[self.hypothesis_index]
        self.x = h.x.copy()
        self._anchor = Anchor.of(h.anchor)
        self.result = h
        self._take_proportions(h)
        self.changed.emit(Change.POSE)
        self.changed.emit(Change.HYPOTHESES)
        return self.hypothesis_index

    def choose_hypothesis(self, i: int) -> int:
        """Show alternative ``i`` (0-based, as listed in :attr:`hypotheses`)."""
        if not 0 <= i < len(self.hypotheses):
            raise ConstraintError(f"no alternative {i + 1} (there are {len(self.hypotheses)})")
        if i != self.hypothesis_index:
            self.cycle_hypothesis(i - self.hypothesis_index)
        return self.hypothesis_index

    # ------------------------------------------------------------------ direct posing
    def select_joint(self, name: str | None) -> str | None:
        """Select the joint to turn: a CMU joint name, or a landmark at a joint
        (``"left_elbow"`` -> ``lradius``, ``"head"`` -> the head); None clears the
        selection. Emits ``Change.SELECTION``; returns the joint's name."""
        self.selected = None if name is None else joint_of(self.character, name)
        self.changed.emit(Change.SELECTION)
        return self.selected

    def rotate_joint(self, axis: Sequence[float], degrees: float, joint: str | None = None) -> str:
        """Turn a joint (default: the selected one) by ``degrees`` about the world
        direction ``axis`` through it. The joint's turned world orientation (from the
        pose on screen) becomes an ``orientation3d`` constraint the solver keeps, so
        the clicks and pins still hold and the rest of the body follows naturally; what
        the joint cannot do itself (a hinge turned about another axis, a turn past its
        limits) the joints above it do, as far as the prior finds natural.
        Orientations given before to joints below it turn with it (a forearm turned
        earlier goes along with its shoulder). Turning the same joint again changes
        the same constraint, and a run of turns of one joint is one undo step. With
        too few clicks to hold the figure (:meth:`determined`), the pelvis is held
        where it is while solving, so the turn does not spin the whole body. Refused
        (:class:`ConstraintError`, nothing changes) for a rigid joint. Returns the
        constraint's id."""
        ch = self.character
        name = joint_of(ch, joint) if joint is not None else self.selected
        if name is None:
            raise ConstraintError(
                "select a joint first (click it in the 3D view, or Ctrl+click it on the photo)"
            )
        x1, turn, target = turned_pose(ch, self.x, name, axis, degrees)
        anchor = self._anchor  # a consensus's: the rest of the body stays through the turn

        def do() -> str:
            cid = keep_turn(ch, self.cset, name, turn, target)
            self.x = x1
            self._solve_turned(anchor, name)
            return cid

        again = self._turning == (name, self.edits)  # one undo step for a held arrow key
        cid = self._edit(f"turn {joint_label(ch, name)}", do, solve=False, merge=again)
        self._turning = (name, self.edits)
        return cid

    def _solve_held(self) -> SolveResult | None:
        """Solve warm; with too few clicks to pin the figure down, the pelvis (place and
        orientation, unless the user turned it) is held during this solve only: an
        orientation alone would otherwise be met by turning the whole body."""
        if determined(self.cset) or not self.cset.enabled():
            return self.solve()
        held = pelvis_held(self.character, self.cset, self.x)
        try:
            res = self.solver.solve(held, x0=self.x)
        except ConstraintError:
            raise
        except Exception as exc:
            raise ConstraintError(
                f"the solver failed on these constraints ({type(exc).__name__}: {exc})"
            ) from exc
        energy, terms = self.solver.energy(self.cset, res.x)  # the user's energy
        res = replace(res, energy=energy, energies=terms)
        self._adopt(res)
        return res

    # ------------------------------------------------------------------ mirroring
    def mirror_pose(self) -> int:
        """Mirror the pose left <-> right in the character's own frame
        (:func:`core.body.mirror.mirror_pose`: the pelvis keeps its place and heading), and
        every constraint with it (:func:`core.annotate.mirroring.mirror_constraints`), as
        one undoable edit. So the mirrored pose stays through later edits, dragging and
        turning work on it as on any pose, and Undo takes it all back. A consensus
        mirrored stays the mirrored consensus: its anchor goes along. (The clicks then
        no longer mark the person in the photo: Undo, or Swap left/right clicks for an
        annotator's side swap.) Returns the number of constraints mirrored."""
        ch = self.character
        S, c0 = mirror.sagittal_reflection(ch, self.x)
        x1 = mirror.mirror_pose(ch, self.x)
        anchor = None if self._anchor is None else self._anchor.mirrored(ch, S, c0)

        def do() -> int:
            n = mirroring.mirror_constraints(ch, self.cset, x1, S, c0)
            self.x = x1
            self._anchor = anchor
            self.result = None
            if self.cset.enabled():
                self._solve_held()
            else:
                self.changed.emit(Change.POSE)
            return n

        return self._edit("mirror pose", do, solve=False)

    def mirror_limb(self, limb: str | None = None) -> str:
        """Pose the other limb as ``limb`` (default: the limb of the selected joint)
        is, mirrored (:func:`core.body.mirror.mirror_limb`), as one undoable edit. The
        other limb's joints are held in their new orientations, as if turned by hand,
        and its clicks move with it (:func:`core.annotate.mirroring.hold_limb`), so the
        copy stays. Returns the limb posed (``right_arm`` for the left arm)."""
        ch = self.character
        if limb is None:
            limb = mirroring.limb_to_copy(ch, self.selected)
        dest, joints, x1 = mirroring.mirrored_limb(ch, self.x, limb)
        anchor = self._anchor  # a consensus's: the rest of the body keeps its place

        def do() -> str:
            mirroring.hold_limb(ch, self.cset, joints, x1)
            self.x = x1
            self._solve_turned(anchor, ch.names[min(joints)])  # the limb's top joint
            return dest

        return self._edit(f"mirror {words(limb)}", do, solve=False)

    def swap_sides(self) -> int:
        """Swap left and right in the photo's annotations
        (:func:`core.annotate.mirroring.swap_sides`: an annotator's side swap, or a
        person seen from behind), then a solve from scratch (the figure turns around).
        One undoable edit; returns how many constraints changed side."""

        def do() -> int:
            n = mirroring.swap_sides(self.character, self.cset, self.x)
            if n:
                self.solve(cold=True)
            return n

        return self._edit("swap left and right", do, solve=False)

    # ------------------------------------------------------------------ files
    def export_bvh(
        self,
        path: str | os.PathLike,
        unit: str = "cm",
        rest: str = "tpose",
        proportions: str = "figure",
        placement: str = "floor",
    ) -> None:
        """The pose as a one-frame BVH; ``rest``: the skeleton's rest pose, the standard
        T-pose by default (what retargeting tools expect, docs/mocap.md) or ``"cmu"``;
        on the figure's own skeleton (scaled OFFSETs) or, with
        ``proportions="standard"``, on the standard adult's; standing on the floor over
        the origin, or with ``placement="camera"`` where the photo's camera sees it."""
        from core.retarget.export import write_character_bvh

        write_character_bvh(
            path,
            self.character,
            self.x[None, :],
            fps=30.0,
            unit=unit,
            rest=rest,
            proportions=proportions,
            placement=placement,
        )

    def save_constraints(self, path: str | os.PathLike) -> None:
        self.cset.save(path)

    def load_constraints(self, path: str | os.PathLike) -> None:
        """Replace the constraints by a saved set (its cameras included); undoable."""
        new = ConstraintSet.load(path, self._standard)
        sk.rederive_sketches(new)
        if PHOTO not in new.cameras:
            new.set_camera(PHOTO, self.camera)
        theirs, mine = new.cameras[PHOTO], self.camera
        if (theirs.width, theirs.height) != (mine.width, mine.height):
            raise ConstraintError(
                f"{path}: made on a {theirs.width}x{theirs.height} photo; this photo is "
                f"{mine.width}x{mine.height} (its clicks would not land where they were made)"
            )

        self.replace_constraints(new, "load constraints")

    def replace_constraints(self, new: ConstraintSet | dict, label: str) -> None:
        """Another constraint set for this photo (loaded, or keypoints imported into
        the session), as one undoable edit."""
        if not isinstance(new, ConstraintSet):
            new = ConstraintSet.from_dict(new, self._standard, label)
        if PHOTO not in new.cameras:
            raise ConstraintError(f"{label}: the constraint set has no {PHOTO!r} camera")

        def do() -> None:
            self.cset = new

        self._edit(label, do)
        self.changed.emit(Change.CAMERA)

    def _checked_pose(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.character.n_pose,) or not np.all(np.isfinite(x)):
            raise ConstraintError(f"pose: expected {self.character.n_pose} finite numbers")
        return x.copy()


_TOKENS = itertools.count(1)
