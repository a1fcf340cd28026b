"""Posing one photo: the model behind the application's main window.

A :class:`Posing` holds what the user is working on for one photo (the constraint set
with its "photo" camera, the current pose, the alternative poses the depth search
found) and offers every action of the window as a method: drag a body point, add a
distance, a bone direction, a pin, a 3D point, sketch a limb or the spine, change a
sigma, undo, cycle the hypotheses, select and turn a joint, mirror the pose or a limb,
swap the photo's left and right, export BVH.  It is plain Python (no Qt): the window
calls these methods and redraws on :attr:`Posing.changed`; tests call them directly.

Solving is incremental, as the paper's interface needs: every edit warm-starts the
solver from the pose on screen (a few milliseconds, ``posetrace bench solve``), so the
pose follows the mouse.  The thorough search (cold starts from the prior's component
means plus depth-flipped limbs, ``posetrace solve``'s default) takes longer; the window
runs :func:`search` in a separate process after an edit and hands the result back through
:meth:`Posing.offer`, which adopts it only if the constraints did not change meanwhile
and it is clearly better.
"""

from __future__ import annotations

import copy
import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.joint_fit import fit_coordinates
from core.body.proportions import Proportions, proportions_of, scaled_character
from core.body.skeleton import LANDMARKS, Character
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.geometry.metrics import mpjpe
from core.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix
from core.solve import sketch as sk
from core.solve.click_sigma import search_energy
from core.solve.constraints import (
    Constraint,
    ConstraintSet,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Orientation3D,
    Point2D,
    Point3D,
    resolve_point,
)
from core.solve.solver import SolveOptions, Solver, SolveResult
from core.util.events import Signal

PHOTO = "photo"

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

#: Energy drop (relative) a background search must bring before it replaces the pose
#: on screen: a sudden jump to a barely better pose is worse than none.
ADOPT_RELATIVE_GAIN = 1e-3

#: A search's consensus answer (core.solve.solver.SolveOptions.consensus_temperature) and the
#: lowest minimum it comes from: that minimum is offered as an alternative too when the
#: two differ by more than this (metres, mean over the joints)
SHOWN_MINIMUM_M = 0.01

#: Constraint sources that count as clicks: the user's (None), imported keypoints and
#: the detector's points (core.photo.detect).
CLICK_SOURCES = (None, "keypoints", "detect")

#: LM iterations per mouse move while dragging: with 8 the dragged point stays as near
#: the mouse as with 20 (``posetrace bench drag``'s ``tracking_px``: the next move
#: continues from this pose) at about half the time per move; release solves in full.
DRAG_ITERATIONS = 8

#: The torso's joints, which a drag of a limb leaves anchored (:meth:`Posing._anchored`).
TORSO_JOINTS = frozenset({"root", "lowerback", "upperback", "thorax"})
#: How far (px) a drag goes before its anchor gives way: beyond it the anchor's sigma
#: grows in proportion (twice as far, twice the sigma), so that a far reach is followed.
ANCHOR_FADE_PX = 20.0
#: Joints this close (mean, metres) are the same pose (a pose read back from a file).
SAME_POSE_M = 1e-4
#: The ids of an anchor's constraints (never in the user's set, only in solves' copies).
ANCHOR_ID = "anchor-"

#: 2D points (a 3D point counts twice) before the background search runs (see
#: :meth:`Posing.determined`).
MIN_POINTS_FOR_SEARCH = 4


@dataclass
class _State:
    """What undo restores: the constraint set as JSON and the pose."""

    constraints: dict
    x: np.ndarray
    label: str
    anchor: tuple[np.ndarray, float] | None = None


@dataclass
class SearchRequest:
    """A snapshot for :func:`search`, safe to hand to another thread."""

    constraints: dict
    x: np.ndarray
    version: int
    owner: int  # which Posing asked (a result never lands on another photo)
    hypotheses: int
    starts: int
    max_seconds: float
    #: False: only offer the alternatives, never replace the pose on screen (a photo
    #: just opened shows what the user left there, maybe an alternative they chose)
    adopt: bool = True


@dataclass
class DragRequest:
    """A snapshot for one mouse move's warm solve (:func:`drag_solve`): the window
    solves a drag in a separate process, so the GUI thread only draws."""

    constraints: dict
    #: the pose on screen when asked: the warm start, and the check that nothing else
    #: moved the pose before the answer came (:meth:`Posing.offer_drag`)
    x: np.ndarray
    options: SolveOptions
    owner: int
    drag: int  # which drag of that photo (an answer never lands on a later drag)
    #: the constraints carry the consensus's anchor (:meth:`Posing._anchored`):
    #: :func:`drag_solve` scores the answer's energy on the user's own set
    anchored: bool = False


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
        #: emit(kind): "constraints", "pose", "camera", "hypotheses", "history" (undo stack)
        self.changed = Signal()
        self._undo: list[_State] = []
        self._redo: list[_State] = []
        self._drag: tuple[str, str] | None = None  # (landmark, constraint id)
        self._drag_from = np.zeros(2)  # where the drag began (px)
        self._drags = 0  # drags begun (DragRequest.drag)
        #: LM iterations per mouse move (``posetrace bench drag`` lifts it for a baseline)
        self.drag_iterations = DRAG_ITERATIONS
        self._drag_state: _State | None = None
        self._token = next(_TOKENS)
        #: the joint the user turns (a CMU joint name), see :meth:`select_joint`
        self.selected: str | None = None
        self._turning: tuple[str, int] | None = None  # (joint, edits) of the last turn
        #: the consensus on screen's pull (SolveResult.anchor), kept in the warm solves
        #: of drags, turns and mirrors until another edit, another pose or the next
        #: search (see _anchored)
        self._anchor: tuple[np.ndarray, float] | None = None
        self._turned: str | None = None  # the joint a turn's solve leaves free

    @property
    def token(self) -> int:
        """This posing's identity for its background searches: an answer whose request
        carries another token was asked by another photo (or a posing since replaced)."""
        return self._token

    @property
    def anchor(self) -> tuple[np.ndarray, float] | None:
        """The consensus on screen's pull (targets (J, 3), sigma m), or None: what keeps
        the rest of the figure where the consensus put it during drags and turns."""
        return self._anchor

    @anchor.setter
    def anchor(self, value: tuple[np.ndarray, float] | None) -> None:
        self._anchor = value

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
        places += [(n, np.asarray(c.target)) for n, c in self._point2d().items()]
        for name, uv in places:
            d = float(np.linalg.norm(uv - p))
            if d <= dist and name in LANDMARKS:
                best, dist = name, d
        return best

    def _point2d(self) -> dict[str, Point2D]:
        """The 2D clicks by landmark: the user's and imported detector keypoints (not
        those a sketch derived).  Dragging one moves it, whichever made it."""
        return {
            _landmark_of(c): c
            for c in self.cset
            if isinstance(c, Point2D)
            and c.source in CLICK_SOURCES
            and _landmark_of(c) is not None
            and c.camera == PHOTO
        }

    def clicks(self) -> list[Point2D]:
        """Every 2D click on the photo (user's and keypoints, any body point)."""
        return [
            c
            for c in self.cset.enabled()
            if isinstance(c, Point2D) and c.source in CLICK_SOURCES and c.camera == PHOTO
        ]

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
        c = self._point2d().get(landmark)
        return c.id if c else None

    @property
    def energy(self) -> float | None:
        return None if self.result is None else self.result.energy

    # ------------------------------------------------------------------ undo
    def _snapshot(self, label: str) -> _State:
        return _State(self.cset.to_dict(), self.x.copy(), label, self._anchor)

    def _record(self, label: str) -> None:
        self._undo.append(self._snapshot(label))
        del self._undo[:-200]
        self._redo.clear()

    def _restore(self, st: _State) -> None:
        # the alternatives belong to the constraints: undoing a pick among them (Tab)
        # or anything else that left the constraints as they are keeps them
        keep = self.hypotheses if st.constraints == self.cset.to_dict() else []
        self.cset = ConstraintSet.from_dict(st.constraints, self._standard, "undo")
        self.x = st.x.copy()
        self._anchor = st.anchor
        self._touched()
        self.result = None
        if keep:
            self.hypotheses = keep
            self.hypothesis_index = int(
                np.argmin([pose_distance(self.character, h.x, self.x) for h in keep])
            )
        self.changed.emit("constraints")
        self.changed.emit("pose")
        if keep:
            self.changed.emit("hypotheses")

    def can_undo(self) -> bool:
        return bool(self._undo)

    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo_label(self) -> str:
        return self._undo[-1].label if self._undo else ""

    def undo(self) -> bool:
        if not self._undo or self._drag is not None:  # not in the middle of a drag
            return False
        st = self._undo.pop()
        self._redo.append(self._snapshot(st.label))
        self._restore(st)
        return True

    def redo(self) -> bool:
        if not self._redo or self._drag is not None:
            return False
        st = self._redo.pop()
        self._undo.append(self._snapshot(st.label))
        self._restore(st)
        return True

    def _edit(self, label: str, fn, *, solve: bool = True):
        """Run one edit with undo; a failing edit leaves everything as it was."""
        before = self._snapshot(label)
        result = self.result
        self._anchor = None  # the edit is the user's: the figure settles where it asks
        try:
            out = fn()
            if solve:
                self.solve()
        except Exception:
            self.cset = ConstraintSet.from_dict(before.constraints, self._standard, "undo")
            self.x, self.result, self._anchor = before.x, result, before.anchor
            self.changed.emit("constraints")
            self.changed.emit("pose")
            raise
        self._undo.append(before)
        del self._undo[:-200]
        self._redo.clear()
        self._touched()
        self.changed.emit("constraints")
        self.changed.emit("history")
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

        return self._edit(f"move {landmark}", do)

    def begin_drag(self, landmark: str | None = None, *, click: str | None = None) -> None:
        """Start dragging a body point (``landmark``), or an existing click by its id
        (``click``: e.g. a detector's neck, on a point that is no landmark); one undo
        step for the whole drag.  A detector's keypoint becomes the user's click."""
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
        self._drag_state = self._snapshot(f"drag {name}")
        if cid is None:
            uv = self.landmark_pixels()[landmark]
            cid = self.cset.add(Point2D(point=landmark, target=tuple(uv), camera=PHOTO))
            self._touched()
            self.changed.emit("constraints")
        elif self.cset[cid].source is not None:  # a detector keypoint the user corrects
            # it becomes the user's click, on the landmark the user sees (a detector's
            # point may sit a few cm off it: core.photo.detect.MAPPING)
            point = name if name in LANDMARKS else self.cset[cid].point
            self.cset.update(cid, source=None, sigma=None, point=point)
            self._touched()
            self.changed.emit("constraints")
        self._drag = (name, cid)
        self._drag_from = np.asarray(self.cset[cid].target, dtype=float).copy()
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
        """Move the dragged point's target and warm-solve: the pose follows the mouse.
        ``solve=False`` only moves the target (the window solves the move in its drag
        process: :meth:`drag_request`, :meth:`offer_drag`)."""
        if self._drag is None:
            raise ConstraintError("no drag in progress (call begin_drag first)")
        self.cset.update(self._drag[1], target=tuple(pixel))
        self._touched()
        self.changed.emit("drag")
        return self.solve_move() if solve else None

    def solve_move(self) -> SolveResult | None:
        """Warm-solve the drag as it is, with :meth:`drag_options` (one mouse move)."""
        if self._drag is None:
            raise ConstraintError("no drag in progress (call begin_drag first)")
        full = self.solver.options
        self.solver.options = self.drag_options()
        try:
            return self.solve()
        finally:
            self.solver.options = full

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
        """A snapshot of the drag as it is now for :func:`drag_solve` (None: no drag, or
        nothing to solve)."""
        if self._drag is None or not self.cset.enabled():
            return None
        cset = self._anchored()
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
        if self._drag is None:
            return
        try:
            self.solve()  # the whole iteration budget, once
            self._hold_anchor()
        finally:  # the drag ends whatever the solver did; its undo step is kept
            if self._drag_state is not None:
                self._undo.append(self._drag_state)
                del self._undo[:-200]
                self._redo.clear()
            self._drag = None
            self._drag_state = None
            self.changed.emit("constraints")
            self.changed.emit("history")

    @property
    def dragging(self) -> str | None:
        return self._drag[0] if self._drag else None

    def add_distance2d(self, a: str, b: str, pixels: float | None = None) -> str:
        """Keep the image distance between two body points (default: as it is now)."""
        if pixels is None:
            pixels = self.pixel_distance(a, b)
        return self._edit(
            f"distance {a}-{b}",
            lambda: self.cset.add(Distance2D(a=a, b=b, distance=pixels, camera=PHOTO)),
        )

    def add_distance3d(self, a: str, b: str, metres: float | None = None) -> str:
        """Keep the 3D distance between two body points (default: as it is now)."""
        if metres is None:
            metres = float(np.linalg.norm(self.landmark_position(a) - self.landmark_position(b)))
        return self._edit(
            f"3D distance {a}-{b}",
            lambda: self.cset.add(Distance3D(a=a, b=b, distance=metres)),
        )

    def add_direction(self, a: str, start: Sequence[float], end: Sequence[float]) -> str:
        """The bone from landmark ``a`` to the next one along the limb should point from
        pixel ``start`` to pixel ``end`` (a drag along the bone in the photo)."""
        b = NEXT_LANDMARK.get(a)
        if b is None:
            raise ConstraintError(f"{a!r} starts no bone to give a direction to")
        d = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
        c = Orientation2D(a=a, b=b, direction=tuple(d), camera=PHOTO)
        from core.solve.feedback import never_met

        why = never_met(self.character, c)  # refused now, not left to fight the clicks
        if why:
            raise ConstraintError(f"direction {a} – {b}: {why}")
        return self._edit(f"direction {a}-{b}", lambda: self.cset.add(c))

    def pin(self, landmark: str) -> str:
        """Keep a body point where it is in 3D (the paper's fixed constraint)."""
        return self._edit(f"pin {landmark}", lambda: self.cset.add_fixed(landmark, self.x))

    def add_point3d(self, landmark: str, target: Sequence[float]) -> str:
        return self._edit(
            f"3D point {landmark}",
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
            sk.remove_sketch(self.cset, sketch_id)
            return sk.add_limb_sketch(
                self.cset,
                rec["stroke"],
                rec.get("camera", PHOTO),
                limb,
                x=self.x,
                sigma_px=rec.get("sigma_px"),
                sigma_dir=rec.get("sigma_dir"),
                end_sigma_px=rec.get("end_sigma_px"),
                sketch_id=sketch_id,
            )

        return self._edit(f"limb of {sketch_id}", do)

    def remove(self, cid: str) -> None:
        """Remove a constraint; a sketch's constraint removes the whole sketch."""
        c = self.cset[cid]
        if c.source is not None and any(r.get("id") == c.source for r in self.cset.sketches):
            self._edit(f"remove {c.source}", lambda: sk.remove_sketch(self.cset, c.source))
        else:
            self._edit(f"remove {c.label}", lambda: self.cset.remove(cid))

    def set_sigma(self, cid: str, sigma: float) -> Constraint:
        return self._edit("sigma", lambda: self.cset.update(cid, sigma=sigma))

    def set_enabled(self, cid: str, enabled: bool) -> Constraint:
        return self._edit(
            "enable" if enabled else "disable", lambda: self.cset.update(cid, enabled=enabled)
        )

    def set_prior_weight(self, w: float) -> None:
        self._edit("prior weight", lambda: self.cset.set_prior_weight(w))

    def set_focal(self, focal: float) -> None:
        """Change the photo's focal length (pixels); the pose is solved again."""

        def do() -> None:
            self.cset.set_camera(PHOTO, self.camera.with_focal(focal))

        self._edit("focal length", do)
        self.changed.emit("camera")

    def clear(self) -> None:
        self._edit("clear", self.cset.clear, solve=False)
        self.result = None

    def reset_pose(self) -> None:
        """Back to the standing pose (the constraints stay)."""
        self._record("reset pose")
        self.x = self.standing_pose()
        self._anchor = None
        self._touched()
        self.result = None
        self.changed.emit("pose")

    # ------------------------------------------------------------------ solving
    def solve(self, cold: bool = False) -> SolveResult | None:
        """Warm-start from the pose on screen (``cold``: a multi-start from the prior's
        component means instead); None when there is nothing to solve for.  The search
        that also tries cold starts and depth flips is :func:`search`, in the
        background: a cold multi-start here took 98-188 ms per edit (14 clicks)."""
        if not self.cset.enabled():
            self.result = None
            return None
        if cold:
            self._anchor = None  # a pose from scratch is no longer the consensus
        cset = self.cset if cold else self._anchored()
        res = solve_or_say(self.solver, cset, None if cold else self.x)
        if cset is not self.cset:
            res = self._scored(res)
        self._adopt(res)
        return res

    def _anchored(self) -> ConstraintSet:
        """The set a warm solve uses: the user's own, or, while a consensus answer (or a
        drag of it) is on screen, a copy with its pull (``SolveResult.anchor``): a
        ``point3d`` per joint at the pull's target and sigma, the dragged point's limb
        left free (its joint, the joints below it, and above it up to the torso: a
        dragged wrist frees the arm, the collarbone included; the pelvis frees all), or
        the turned joint's (:meth:`rotate_joint`).

        Why: the consensus is the minimum of the user's energy plus that pull, not of the
        user's energy; without the pull the first mouse move would settle the whole
        figure at the nearest minimum (1.6-2.1 cm, and 5-7.5 cm in one photo in ten:
        docs/app.md), the limbs the user is not touching included. With it, a drag or a
        turn moves what it moves. The next search's answer replaces the anchor."""
        if self._anchor is None:
            return self.cset
        targets, sigma = self._anchor
        free, ch, sigma = self._free_joints(), self.character, sigma * self._fade()
        held = self.cset.copy()
        for k, (name, target) in enumerate(zip(ch.names, targets, strict=True)):
            if k not in free:
                held.add(Point3D(point=name, target=target, sigma=sigma, id=ANCHOR_ID + name))
        return held

    def _free_joints(self) -> set[int]:
        """The joints an anchored solve leaves free: the dragged click's limb, or the
        turned joint's (see :meth:`_anchored`); none otherwise."""
        ch = self.character
        moving = []
        if self._drag is not None:  # the joint the dragged click's point rides on
            c = self.cset[self._drag[1]]
            moving.append(resolve_point(ch, c.point, c.label).joint)
        if self._turned is not None:  # (a turn may come during a drag)
            moving.append(ch.joint_index(self._turned))
        free: set[int] = set()
        for j in moving:
            free |= {k for k in range(len(ch.joints)) if k == j or _below(ch, k, j)}
            k = ch.joints[j].parent
            while k >= 0 and ch.joints[k].name not in TORSO_JOINTS:
                free.add(k)
                k = ch.joints[k].parent
        return free

    def _fade(self) -> float:
        """How much the anchor's sigma has grown: 1 until the drag is
        :data:`ANCHOR_FADE_PX` from where it began, then in proportion (a far reach is
        followed)."""
        if self._drag is None:
            return 1.0
        moved = np.linalg.norm(np.asarray(self.cset[self._drag[1]].target) - self._drag_from)
        return max(1.0, float(moved) / ANCHOR_FADE_PX)

    def _hold_anchor(self) -> None:
        """After an anchored drag or turn, before it lets go: the limb it moved is held
        where it is now (its anchor targets become its joints), and so is the whole
        figure after a drag that went far enough for the anchor to give way. Kept as
        they were, the consensus's targets would pull them back at full strength on the
        next press (tens of centimetres after a far drag). The rest keeps the
        consensus's own targets, at whose balance it stays."""
        if self._anchor is None:
            return
        targets, sigma = self._anchor
        now = K.joint_positions(self.character, self.x)
        held = now if self._fade() > 1.0 else targets.copy()
        free = sorted(self._free_joints())
        held[free] = now[free]
        self._anchor = (held, sigma)

    def _solve_turned(self, anchor: tuple[np.ndarray, float] | None, joint: str) -> None:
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
        self.changed.emit("pose")

    def _take_proportions(self, res: SolveResult) -> None:
        """A pose is for its figure: fitted proportions come with it (the user's Fit
        proportions choice stays)."""
        p, mine = res.proportions, self.cset.proportions
        if p is None or mine is None or p.key() == mine.key():
            return
        self.cset.set_proportions(p.with_fit(mine.fit))
        self.changed.emit("proportions")

    # ------------------------------------------------------------------ proportions
    def set_proportions(self, p: Proportions | None) -> None:
        """Another preset, scales or Fit proportions choice for this photo (undoable);
        the pose is solved again on the new figure."""
        if p is not None and not isinstance(p, Proportions):
            raise ConstraintError("proportions: expected Proportions or None")

        def do() -> None:
            self.cset.set_proportions(p)

        self._edit("proportions", do, solve=bool(self.cset.enabled()))
        self.changed.emit("proportions")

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
        self.changed.emit("proportions")
        return self.result

    def determined(self) -> bool:
        """Whether the constraints pin the figure down enough for a search from the
        prior's component means to make sense: with one or two clicks the root's depth
        and most joints are free, and a cold start would put the figure anywhere along
        the rays (a jump the user did not ask for)."""
        return determined(self.cset)

    def search_request(
        self, hypotheses: int = 3, starts: int = 10, max_seconds: float = 5.0, adopt: bool = True
    ) -> SearchRequest | None:
        """A snapshot for the thorough search (:func:`search`), None if there is nothing
        to solve or too little to search with (:meth:`determined`)."""
        if not self.cset.enabled() or not self.determined():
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
        gain = ADOPT_RELATIVE_GAIN * max(1.0, abs(here))
        # a consensus (SolveOptions.consensus_temperature) is a little above its minimum and closer
        # to the truth: it replaces the pose on screen unless that is clearly lower (search energy)
        ranked = search_energy(self.solver, self.cset, self.x, best) if best.minimum else here
        better = best.minimum_energy <= ranked + gain if best.minimum else best.energy < here - gain
        if request.adopt and better:
            self._adopt(replace(best, hypotheses=[]))
            self._anchor = best.anchor
            here, terms = best.energy, best.energies
        elif self._anchor is None and best.anchor is not None:
            # the pose on screen is this consensus already (a session saved with it,
            # reopened; a photo solved in a batch): it gets its anchor back
            if pose_distance(self.character, best.x, self.x) < SAME_POSE_M:
                self._anchor = best.anchor
        # the search's consensus answer stays first, the rest by energy; the lowest minimum
        # it comes from is an alternative too when it looks different (the most natural
        # pose by the prior)
        lead = [hyps[0]] if hyps[0].minimum is not None else []
        rest = list(hyps[len(lead) :])
        if lead and pose_distance(self.character, lead[0].minimum.x, lead[0].x) > SHOWN_MINIMUM_M:
            rest.append(lead[0].minimum)
        # the pose on screen is one of the alternatives, whether the search found it or not
        current = self.x
        if all(
            pose_distance(self.character, h.x, current) > self.options.distinct_mpjpe
            for h in lead + rest
        ):
            on_screen = self.result
            if on_screen is None or not np.array_equal(on_screen.x, current):
                on_screen = SolveResult(current.copy(), here, terms, 0, 0.0, True, "on screen")
            rest.append(on_screen)
        hyps = lead + sorted(rest, key=lambda h: h.energy)
        self.hypotheses = list(hyps)
        self.hypothesis_index = int(
            np.argmin([pose_distance(self.character, h.x, current) for h in self.hypotheses])
        )
        self.changed.emit("hypotheses")
        return True

    def cycle_hypothesis(self, step: int = 1) -> int:
        """Show the next (or previous) alternative pose; returns its index."""
        if len(self.hypotheses) < 2:
            return self.hypothesis_index
        self.hypothesis_index = (self.hypothesis_index + step) % len(self.hypotheses)
        self._record("alternative pose")
        h = self.hypotheses[self.hypothesis_index]
        self.x = h.x.copy()
        self._anchor = h.anchor
        self.result = h
        self._take_proportions(h)
        self.changed.emit("pose")
        self.changed.emit("hypotheses")
        return self.hypothesis_index

    # ------------------------------------------------------------------ direct posing
    def select_joint(self, name: str | None) -> str | None:
        """Select the joint to turn: a CMU joint name, or a landmark at a joint
        (``"left_elbow"`` -> ``lradius``, ``"head"`` -> the head); None clears the
        selection. Emits ``changed("selection")``; returns the joint's name."""
        self.selected = None if name is None else joint_of(self.character, name)
        self.changed.emit("selection")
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
        j = ch.joint_index(name)
        jt = ch.joints[j]
        label = joint_label(ch, name)
        if jt.kind == "rigid":
            raise ConstraintError(
                f"the {label} cannot turn: it is rigid in this character (the motion "
                "capture it was learned from never moves it); turn the joint above it"
            )
        a = np.asarray(axis, dtype=float).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
            raise ConstraintError(f"turn axis: expected a non-zero 3D direction, got {axis!r}")
        if not np.isfinite(degrees):
            raise ConstraintError(f"turn angle: expected a number of degrees, got {degrees!r}")
        _, W = K.world_transforms(ch, self.x)
        turn = rotvec_to_matrix(a / np.linalg.norm(a) * np.radians(degrees))
        x1 = self.x.copy()
        if jt.kind == "free":
            x1[3:6] = matrix_to_rotvec(turn @ W[0])
        else:
            s = ch.coords_of(name)
            A = W[jt.parent].T @ turn @ W[j]
            x1[6 + s.start : 6 + s.stop] = fit_coordinates(ch, j, A, self.x[6:][s])
        # the frame is asked to turn; what the joint cannot do itself (a hinge about
        # another axis, past a limit) the joints above it do, as the solver finds
        target = turn @ W[j]
        anchor = self._anchor  # a consensus's: the rest of the body stays through the turn

        def do() -> str:
            mine = None
            for c in list(self.cset):
                if not isinstance(c, Orientation3D):
                    continue
                k = c.joint_index(ch)
                if k == j:
                    mine = c.id
                elif _below(ch, k, j):  # carried along, as the bones below are
                    self.cset.update(c.id, rotation=turn @ np.asarray(c.rotation))
            if mine is None:
                mine = self.cset.add(Orientation3D(joint=name, rotation=target))
            else:
                self.cset.update(mine, rotation=target, enabled=True)
            self.x = x1
            self._solve_turned(anchor, name)
            return mine

        again = self._turning == (name, self.edits)
        cid = self._edit(f"turn {label}", do, solve=False)
        if again:  # one undo step for a run of turns (a held arrow key)
            del self._undo[-1]
        self._turning = (name, self.edits)
        return cid

    def _solve_held(self) -> SolveResult | None:
        """Solve warm; with too few clicks to pin the figure down, the pelvis (place and
        orientation, unless the user turned it) is held during this solve only: an
        orientation alone would otherwise be met by turning the whole body."""
        if determined(self.cset) or not self.cset.enabled():
            return self.solve()
        ch = self.character
        # a copy of the user's set (cameras, proportions, sketches), plus the holds
        held = self.cset.copy()
        for c in list(held):
            if not c.enabled:
                held.remove(c.id)
        held.add(Fixed(point="pelvis", target=self.landmark_position("pelvis"), id="hold-pelvis"))
        if not any(isinstance(c, Orientation3D) and c.joint_index(ch) == 0 for c in held):
            W0 = K.world_transforms(ch, self.x)[1][0]
            held.add(Orientation3D(joint="root", rotation=W0, id="hold-root"))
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

    def mirror_pose(self) -> int:
        """Mirror the pose left <-> right in the character's own frame
        (:func:`core.body.mirror.mirror_pose`: the pelvis keeps its place and heading), and
        every constraint with it, as one undoable edit: a click goes to the other
        side's body point, at the pixel where the mirrored figure has it (a bone
        direction and a 2D distance likewise), a pin or 3D point to the other side's
        body point at the reflected place, a turned joint onto the other side's joint;
        a limb or spine sketch becomes the plain constraints it made (its stroke no
        longer lies along the figure). So the mirrored pose stays through later edits,
        dragging and turning work on it as on any pose, and Undo takes it all back.
        (The clicks then no longer mark the person in the photo: Undo, or Swap
        left/right clicks for an annotator's side swap.) Returns the number of
        constraints mirrored."""
        from core.body import mirror

        ch = self.character
        S, c0 = mirror.sagittal_reflection(ch, self.x)
        x1 = mirror.mirror_pose(ch, self.x)
        anchor = None
        if self._anchor is not None:
            # a consensus mirrored stays the mirrored consensus: its anchor goes along
            # (without it, the solve after the mirror settled the sample 8.4 cm away)
            targets, sigma = self._anchor
            mirrored = np.empty_like(targets)
            for k, name in enumerate(ch.names):
                m = ch.joint_index(mirror.mirror_joint_name(ch, name))
                mirrored[m] = S @ (targets[k] - c0) + c0
            anchor = (mirrored, sigma)

        def do() -> int:
            n = 0
            for c in list(self.cset):
                if c.screen:
                    fields = self._screen_fields(c, x1, mirrored=True)
                elif isinstance(c, Point3D):  # and pins
                    t = S @ (np.asarray(c.target, dtype=float) - c0) + c0
                    fields = {"point": mirror.mirror_body_point(ch, c.point), "target": t}
                elif isinstance(c, Orientation3D):
                    R = S @ np.asarray(c.rotation) @ mirror.S0
                    fields = {"joint": mirror.mirror_body_point(ch, c.joint), "rotation": R}
                else:
                    fields = {
                        f: mirror.mirror_body_point(ch, getattr(c, f)) for f in c.point_fields
                    }
                if c.source is not None and c.source not in CLICK_SOURCES:
                    fields["source"] = None  # a sketch's: the stroke is dropped below
                self.cset.update(c.id, **fields)
                n += 1
            if self.cset.sketches:
                self.cset.sketches.clear()
            self._mirror_detector_ids()
            self.x = x1
            self._anchor = anchor
            self.result = None
            if self.cset.enabled():
                self._solve_held()
            else:
                self.changed.emit("pose")
            return n

        return self._edit("mirror pose", do, solve=False)

    def _screen_fields(self, c: Constraint, x: np.ndarray, mirrored: bool) -> dict:
        """New fields of a photo constraint so that it holds pose ``x`` as it is: its
        body points (on the other side when ``mirrored``) and its pixel target, 2D
        distance or direction read off ``x``."""
        from core.body import mirror

        ch = self.character
        names = {f: getattr(c, f) for f in c.point_fields}
        if mirrored:
            names = {f: mirror.mirror_body_point(ch, p) for f, p in names.items()}
        cam = self.cset.cameras[c.camera]
        specs = [resolve_point(ch, names[f], c.label) for f in c.point_fields]
        uv = cam.project(K.point_positions(ch, x, K.compile_points(ch, specs)))
        fields: dict[str, Any] = dict(names)
        if isinstance(c, Point2D):
            fields["target"] = tuple(uv[0])
        elif isinstance(c, Distance2D):
            fields["distance"] = float(np.linalg.norm(uv[0] - uv[1]))
        elif isinstance(c, Orientation2D):
            d = uv[1] - uv[0]
            if np.linalg.norm(d) > 1e-9:
                fields["direction"] = tuple(d / np.linalg.norm(d))
        return fields

    def mirror_limb(self, limb: str | None = None) -> str:
        """Pose the other limb as ``limb`` (default: the limb of the selected joint)
        is, mirrored (:func:`core.body.mirror.mirror_limb`), as one undoable edit. The
        other limb's joints are held in their new orientations (``orientation3d``, as
        if turned by hand, replacing turns given to them before), and its clicks move
        to where the mirrored limb has its body points, so the copy stays. Returns the
        limb posed (``right_arm`` for the left arm)."""
        from core.body import mirror

        ch = self.character
        if limb is None:
            if self.selected is None:
                raise ConstraintError("select a joint of an arm or a leg first")
            limb = mirror.limb_of(ch, self.selected)
            if limb is None:
                raise ConstraintError(
                    f"the {joint_label(ch, self.selected)} is on no arm or leg: select a "
                    "joint of the limb to copy"
                )
        try:
            dest = mirror.mirror_limb_name(limb)
            joints = set(mirror.limb_joints(ch, dest))
        except KeyError as exc:
            raise ConstraintError(str(exc.args[0])) from None
        x1 = mirror.mirror_limb(ch, self.x, limb)
        _, W1 = K.world_transforms(ch, x1)
        moving = [j for j in sorted(joints) if ch.joints[j].kind != "rigid"]

        def on_dest(c: Constraint) -> bool:
            return any(resolve_point(ch, p, c.label).joint in joints for p in c.points())

        anchor = self._anchor  # a consensus's: the rest of the body keeps its place

        def do() -> str:
            for c in list(self.cset):
                if not on_dest(c):
                    continue
                if isinstance(c, Orientation3D):
                    self.cset.remove(c.id)
                elif c.screen:
                    self.cset.update(c.id, **self._screen_fields(c, x1, mirrored=False))
                elif c.enabled:  # a pin or 3D point of the old limb: it would pull back
                    self.cset.update(c.id, enabled=False)
            for j in moving:
                self.cset.add(Orientation3D(joint=ch.names[j], rotation=W1[j]))
            self.x = x1
            self._solve_turned(anchor, ch.names[min(joints)])  # the limb's top joint
            return dest

        return self._edit(f"mirror {limb.replace('_', ' ')}", do, solve=False)

    def swap_sides(self) -> int:
        """Swap left and right in the photo's annotations: every click, bone
        direction, 2D distance and limb sketch goes to the other side's body point at
        the same pixels (an annotator's side swap, or a person seen from behind), then
        a solve from scratch (the figure turns around). 3D constraints stay. One
        undoable edit; returns how many constraints changed side."""
        from core.body import mirror

        ch = self.character

        def do() -> int:
            n = 0
            sketch_ids = {r.get("id") for r in self.cset.sketches}
            for c in list(self.cset):
                if not c.screen or c.source in sketch_ids:
                    continue
                fields = {f: mirror.mirror_body_point(ch, getattr(c, f)) for f in c.point_fields}
                if any(fields[f] != getattr(c, f) for f in fields):
                    self.cset.update(c.id, **fields)
                    n += 1
            for rec in [r for r in self.cset.sketches if r.get("kind") == "limb"]:
                other = mirror.mirror_limb_name(rec["limb"])
                sk.remove_sketch(self.cset, rec["id"])
                sk.add_limb_sketch(
                    self.cset,
                    rec["stroke"],
                    rec.get("camera", PHOTO),
                    other,
                    x=self.x,
                    sigma_px=rec.get("sigma_px"),
                    sigma_dir=rec.get("sigma_dir"),
                    end_sigma_px=rec.get("end_sigma_px"),
                    sketch_id=rec["id"],
                )
                n += 1
            self._mirror_detector_ids()
            if n:
                self.solve(cold=True)
            return n

        return self._edit("swap left and right", do, solve=False)

    def _mirror_detector_ids(self) -> None:
        """A detector's click on an offset point is known by its id (``det-NAME``,
        :func:`_landmark_of`): one moved to the other side gets the other side's id."""
        from core.body import mirror

        old = [
            c
            for c in self.cset
            if isinstance(c, Point2D) and c.source == "detect" and c.id.startswith("det-")
        ]
        new = []
        for c in old:
            base = c.id[4:]
            stem = base.rstrip("'")
            other = mirror.mirror_landmark(stem)
            if other != stem:
                c2 = copy.copy(c)
                c2.id = f"det-{other}{base[len(stem) :]}"
                new.append((c.id, c2))
        for cid, _ in new:
            self.cset.remove(cid)
        self.cset.extend(c2 for _, c2 in new)

    def choose_hypothesis(self, i: int) -> int:
        """Show alternative ``i`` (0-based, as listed in :attr:`hypotheses`)."""
        if not 0 <= i < len(self.hypotheses):
            raise ConstraintError(f"no alternative {i + 1} (there are {len(self.hypotheses)})")
        if i != self.hypothesis_index:
            self.cycle_hypothesis(i - self.hypothesis_index)
        return self.hypothesis_index

    # ------------------------------------------------------------------ files
    def export_bvh(
        self,
        path: str | os.PathLike,
        unit: str = "cm",
        rest: str = "tpose",
        proportions: str = "figure",
    ) -> None:
        """The pose as a one-frame BVH; ``rest``: the skeleton's rest pose, the standard
        T-pose by default (what retargeting tools expect, docs/mocap.md) or ``"cmu"``;
        on the figure's own skeleton (scaled OFFSETs) or, with
        ``proportions="standard"``, on the standard adult's."""
        from core.retarget.export import write_character_bvh

        write_character_bvh(
            path,
            self.character,
            self.x[None, :],
            fps=30.0,
            unit=unit,
            rest=rest,
            proportions=proportions,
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
        self.changed.emit("camera")

    def _checked_pose(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.character.n_pose,) or not np.all(np.isfinite(x)):
            raise ConstraintError(f"pose: expected {self.character.n_pose} finite numbers")
        return x.copy()


def joint_of(ch: Character, name: str) -> str:
    """The joint a name means: a CMU joint, or the joint of a landmark's bone
    (``left_elbow`` -> ``lradius``, ``head`` -> ``head``)."""
    if name in ch.index:
        return name
    if name in LANDMARKS:
        return LANDMARKS[name][0]
    raise ConstraintError(f"unknown joint or body point {name!r}")


def joint_label(ch: Character, name: str) -> str:
    """A joint as a user names it: the landmark at it (``lradius`` -> ``left elbow``)."""
    for lm, (joint, where) in LANDMARKS.items():
        if joint == name and where in ("joint", "mid"):
            return lm.replace("_", " ")
    side = {"l": "left ", "r": "right "}.get(name[:1], "")
    rest = (
        {
            "hipjoint": "pelvis side",  # the bone from the pelvis's centre to the hip
            "toes": "toes",
            "clavicle": "collarbone",
            "wrist": "forearm twist",  # CMU's wrist bone turns the forearm about its axis
            "thumb": "thumb",
        }.get(name[1:])
        if side
        else None
    )
    if rest is not None:
        return side + rest
    return {"lowerback": "lower back", "upperback": "upper back"}.get(name, name)


def _below(ch: Character, j: int, ancestor: int) -> bool:
    """Whether joint ``j`` is a descendant of ``ancestor`` (not itself)."""
    j = ch.joints[j].parent
    while j >= 0:
        if j == ancestor:
            return True
        j = ch.joints[j].parent
    return False


def _landmark_of(c: Point2D) -> str | None:
    """The landmark a click stands for: its point, or for a detector's point on a bone
    offset (core.photo.detect, id ``det-NAME``) the landmark NAME."""
    if isinstance(c.point, str):
        return c.point
    if c.source == "detect" and c.id.startswith("det-"):
        name = c.id[4:].rstrip("'")
        name = {"nose": None, "left_foot_index": "left_toe", "right_foot_index": "right_toe"}.get(
            name, name
        )
        return name if name in LANDMARKS else None
    return None


def determined(cset: ConstraintSet) -> bool:
    """Whether a constraint set pins a figure down: at least
    :data:`MIN_POINTS_FOR_SEARCH` 2D points (a 3D point or pin counts twice).  The rule
    for searching from the prior's means and for calling a photo "posed" (the window
    and ``posetrace session solve`` both ask it)."""
    cons = cset.enabled()
    n2d = sum(1 for c in cons if isinstance(c, Point2D))
    n3d = sum(1 for c in cons if isinstance(c, Point3D))  # fixed pins included
    return n2d + 2 * n3d >= MIN_POINTS_FOR_SEARCH


def default_camera(ch: Character, width: int, height: int) -> PinholeCamera:
    """A photo's default camera (focal = image diagonal, DESIGN), aimed so that the
    character standing in its neutral pose fills the height of the photo: the figure
    the user starts dragging from sits on the photo, not below it."""
    P = K.joint_positions(ch, _standing(ch))
    centre = 0.5 * (P.min(0) + P.max(0))
    return PinholeCamera.for_image(width, height, target=centre)


def search(ch: Character, prior: Any, request: SearchRequest) -> SolveResult:
    """The thorough search for a snapshot (runs in the search process, or any thread:
    its own solver and constraint set, nothing shared with the window)."""
    cset = ConstraintSet.from_dict(copy.deepcopy(request.constraints), ch, "search")
    sk.rederive_sketches(cset)  # hand-written or older sketches get their constraints
    opts = SolveOptions(max_seconds=request.max_seconds, candidates=request.starts)
    return solve_or_say(Solver(ch, prior, opts), cset, None, max(request.hypotheses, 1), "search")


_DRAG_SOLVER: list[Solver] = []  # the drag process's solver, kept between moves


def drag_solve(ch: Character, prior: Any, request: DragRequest) -> SolveResult:
    """One mouse move's warm solve for a snapshot (in the window's drag process): the
    same solve :meth:`Posing.drag_to` makes, on a solver kept between calls (its
    figures' solvers and compiled kernels stay warm)."""
    if not _DRAG_SOLVER or _DRAG_SOLVER[0].ch is not ch or _DRAG_SOLVER[0].prior is not prior:
        _DRAG_SOLVER[:] = [Solver(ch, prior, request.options)]
    solver = _DRAG_SOLVER[0]
    solver.options = request.options
    cset = ConstraintSet.from_dict(request.constraints, ch, "drag")
    sk.rederive_sketches(cset)
    res = solve_or_say(solver, cset, request.x)
    if request.anchored:  # the energy shown is the user's set's, not the anchor's
        for c in list(cset):
            if c.id.startswith(ANCHOR_ID):
                cset.remove(c.id)
        energy, terms = solver.energy(cset, res.x, res.proportions)
        res = replace(res, energy=energy, energies=terms)
    return res


def solve_or_say(
    solver: Solver,
    cset: ConstraintSet,
    x0: np.ndarray | None,
    hypotheses: int = 1,
    what: str = "solver",
) -> SolveResult:
    """``solver.solve(cset, x0=x0, hypotheses=hypotheses)``, a numerical failure (numpy
    or OpenCV on out-of-range input, e.g. a sigma of 1e-9 makes the normal equations
    singular) said in words as a ConstraintError: the window's solves, its drag
    process's and its search process's say it alike."""
    try:
        return solver.solve(cset, x0=x0, hypotheses=hypotheses)
    except ConstraintError:
        raise
    except Exception as exc:
        raise ConstraintError(
            f"the {what} failed on these constraints ({type(exc).__name__}: {exc}); "
            "a sigma or focal length far out of range?"
        ) from exc


def _standing(ch: Character) -> np.ndarray:
    return ch.neutral_pose()


_TOKENS = itertools.count(1)

_STANDING: list[tuple[Character, Any, np.ndarray]] = []


def standing_pose(ch: Character, prior: Any) -> np.ndarray:
    """The pose a new photo starts from: standing straight, arms hanging, as natural
    as the prior makes it.  ``neutral_pose`` (every joint at the data's mean rotation)
    leans its legs forward by about 25 degrees, and the rest pose is a T-pose; this is
    the MAP pose for 3D targets taken from the rest pose with the legs under the hips
    and the arms down (one solve, cached per character and prior)."""
    for c, p, x in _STANDING:
        if c is ch and p is prior:
            return x.copy()
    x0 = ch.rest_pose()
    if prior is None:
        return ch.neutral_pose()

    def at(name: str) -> np.ndarray:
        return K.point_positions(ch, x0, K.compile_points(ch, [name]))[0]

    targets = {n: at(n) for n in ("head", "neck", "pelvis")}
    for side in ("left", "right"):
        hip, sh = at(f"{side}_hip"), at(f"{side}_shoulder")
        for j in ("knee", "ankle"):
            targets[f"{side}_{j}"] = np.array([hip[0], at(f"{side}_{j}")[1], hip[2]])
        arm = {j: abs(at(f"{side}_{j}")[0] - sh[0]) for j in ("elbow", "wrist")}
        targets[f"{side}_elbow"] = sh * [1.05, 1, 1] - [0, arm["elbow"], 0]
        targets[f"{side}_wrist"] = sh * [1.1, 1, 1] - [0, arm["wrist"], -0.03]
    cset = ConstraintSet(ch, {})
    cset.extend(Point3D(point=n, target=tuple(t), sigma=0.01) for n, t in targets.items())
    x = Solver(ch, prior).solve(cset).x
    _STANDING.append((ch, prior, x))
    del _STANDING[:-4]
    return x.copy()


def pose_distance(ch: Character, a: np.ndarray, b: np.ndarray) -> float:
    """Two poses' MPJPE (metres) on the figure ``ch``: how far apart they look."""
    return mpjpe(K.joint_positions(ch, a), K.joint_positions(ch, b))
