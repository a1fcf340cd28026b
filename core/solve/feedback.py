"""What the solver is doing, in the user's words: each constraint's residual in its
own unit, how far that is from its sigma, names a person reads, and the constraints
that can never be met.

The window's constraint list and its solver panel show these; a test (or a script)
calls them without Qt.  Residuals are measured on the pose itself (forward kinematics
and the constraint's camera), in the unit the user thinks in:

=============================  ========  ===========================================
constraint                     unit      value
=============================  ========  ===========================================
2D point, 2D distance          px        ``|P(F(x;p)) - y|``, ``| |P a - P b| - d |``
bone direction                 degrees   angle between the projected bone and the target
3D point, pin, 3D distance     cm        ``|F(x;p) - z|``, ``| |a - b| - D |``
=============================  ========  ===========================================

and ``ratio`` is the solver's own view, ``|weighted residual|`` = the residual over
its sigma (for directions ``(1 - cos angle) / sigma``), so ``ratio**2`` is the
constraint's share of the energy (:func:`check_against_solver` keeps the two in step).
Levels: within sigma (``ok``), within 3 sigma (``warn``), beyond (``bad``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.body import kinematics as K
from core.body.names import (
    bone_name,
    bone_words,
    joint_name,
    keypoint_name,
    point_name,
    words,
)
from core.body.skeleton import Character
from core.solve.constraints import (
    Constraint,
    ConstraintSet,
    Direction3D,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Orientation3D,
    Point2D,
    Point3D,
    resolve_point,
)
from core.solve.problem import Problem

#: |residual| / sigma up to which a constraint counts as met, and as nearly met
OK_RATIO = 1.0
WARN_RATIO = 3.0

UNITS = {
    "point2d": "px",
    "distance2d": "px",
    "orientation2d": "°",
    "point3d": "cm",
    "fixed": "cm",
    "distance3d": "cm",
}


@dataclass(frozen=True)
class Residual:
    """One constraint as the user reads it (see the module docstring)."""

    id: str
    kind: str
    name: str
    value: float  # in ``unit``
    unit: str
    ratio: float  # |residual| / sigma, the solver's weighted residual norm
    level: str  # "ok" | "warn" | "bad" ("off" for a disabled constraint)
    enabled: bool
    sketch: str | None  # the sketch that made it, if any

    @property
    def text(self) -> str:
        """The value with its unit, e.g. ``"3.2 px"``."""
        v = self.value
        digits = 2 if abs(v) < 10 else 1 if abs(v) < 100 else 0
        return f"{v:.{digits}f} {self.unit}".rstrip()


def level(ratio: float) -> str:
    if not math.isfinite(ratio):
        return "bad"
    return "ok" if ratio <= OK_RATIO else "warn" if ratio <= WARN_RATIO else "bad"


# --- names ---------------------------------------------------------------------------

#: The id prefixes of the machine-made points, by their source (a detector's points,
#: core.photo.detect; imported keypoints, core.photo.keypoints; the detector's depth
#: directions): such a point is named by the keypoint it is (``det-left_wrist``: the
#: left wrist), wherever on the bone the detector's mapping puts it.
MACHINE_IDS = {"detect": "det-", "keypoints": "kp-", "detect-depth": "det-depth-"}


def machine_keypoint(c: Constraint) -> str | None:
    """The keypoint a machine-made point is (``det-left_wrist`` -> ``left_wrist``,
    ``kp-nose`` -> ``nose``), or None (the user's, a sketch's, a depth direction)."""
    prefix = MACHINE_IDS.get(c.source or "")
    if prefix is None or c.source == "detect-depth" or not c.id.startswith(prefix):
        return None
    return c.id[len(prefix) :].rstrip("'")


def click_point_name(ch: Character, c: Point2D) -> str:
    """The name of the body point a 2D point is on: its keypoint's for a machine's
    point (``det-left_wrist``: ``left wrist``, wherever on the bone the detector's
    mapping puts it), else :func:`core.body.names.point_name`."""
    kp = machine_keypoint(c)
    return keypoint_name(kp) if kp else point_name(ch, c.point)


def _depth_bone(ch: Character, c: Constraint) -> str:
    """The bone of a direction: the detector's keypoints' for its depth terms."""
    prefix = MACHINE_IDS["detect-depth"]
    if c.source == "detect-depth" and c.id.startswith(prefix):
        a, _, b = c.id[len(prefix) :].rstrip("'").partition("-")
        if a and b:
            return bone_words(keypoint_name(a), keypoint_name(b))
    return bone_name(ch, c.a, c.b)


def constraint_name(ch: Character, c: Constraint, sketch_kind: str | None = None) -> str:
    """A constraint in words: ``"left wrist → photo point"``, ``"left wrist → detector
    point"``, ``"left forearm direction"``, ``"pin: pelvis"``, ``"distance: left wrist –
    right wrist"``, ``"turn: left elbow"``; ``sketch_kind``: the kind of the sketch
    that made it ("limb", "spine"). Its body points are named by
    :func:`core.body.names.point_name` (a machine's point by its keypoint)."""
    where = "photo" if c.camera in (None, "photo") else c.camera
    if isinstance(c, Point2D):
        target = f"{where} point"
        if machine_keypoint(c) is not None or c.source in MACHINE_IDS:
            target = "detector point"
        elif sketch_kind == "limb":  # its id says which: .joint .root .tip
            role = c.id.rsplit(".", 1)[-1]
            target = "sketched joint" if role == "joint" else "stroke end"
        elif sketch_kind is not None:
            target = f"{sketch_kind} curve"
        return f"{click_point_name(ch, c)} → {target}"
    if isinstance(c, Fixed):
        return f"pin: {point_name(ch, c.point)}"
    if isinstance(c, Point3D):
        return f"{point_name(ch, c.point)} → 3D point"
    if isinstance(c, Distance2D):
        return f"distance: {point_name(ch, c.a)} – {point_name(ch, c.b)}"
    if isinstance(c, Distance3D):
        return f"3D distance: {point_name(ch, c.a)} – {point_name(ch, c.b)}"
    if isinstance(c, Orientation2D):
        return f"{bone_name(ch, c.a, c.b)} direction"
    if isinstance(c, Direction3D):
        return f"{_depth_bone(ch, c)} depth"
    if isinstance(c, Orientation3D):
        return f"turn: {point_name(ch, c.joint)}"
    points = " – ".join(point_name(ch, p) for p in c.points())
    return f"{c.kind}: {points}" if points else c.kind


def sketch_name(rec: dict) -> str:
    """``"sketch: left arm"``, ``"sketch: spine"``."""
    if rec.get("kind") == "limb":
        return f"sketch: {words(str(rec.get('limb', 'limb')))}"
    return f"sketch: {rec.get('kind', '?')}"


# --- sigmas in the user's units ----------------------------------------------------------


def sigma_in_units(c: Constraint) -> float:
    """A constraint's sigma in the unit its residual is shown in: px, cm, or for a
    direction the angle whose ``1 - cos`` is the sigma (0.002 -> 3.6 degrees)."""
    s = c.sigma_value
    if UNITS.get(c.kind) == "cm":
        return 100.0 * s
    if UNITS.get(c.kind) == "°":
        return float(np.degrees(np.arccos(max(-1.0, 1.0 - s))))
    return s


def sigma_from_units(c: Constraint, value: float) -> float:
    """The inverse of :func:`sigma_in_units` (what the solver stores)."""
    v = float(value)
    if UNITS.get(c.kind) == "cm":
        return v / 100.0
    if UNITS.get(c.kind) == "°":
        return float(1.0 - np.cos(np.radians(v)))
    return v


# --- what can never be met ---------------------------------------------------------------


def never_met(ch: Character, c: Constraint) -> str | None:
    """Why ``c`` can never be met on this character, or None.  A bone direction on a
    bone that cannot turn on its own (the hand is rigid with the forearm in the
    motion-capture data the prior learned from) only repeats its parent bone's
    direction and fights every click on it."""
    if not isinstance(c, Orientation2D):
        return None
    try:
        a, b = resolve_point(ch, c.a, "a"), resolve_point(ch, c.b, "b")
    except Exception:
        return None
    chain = []  # joints from b's up to a's: b must be on a's bone or below it
    j = b.joint
    while j >= 0 and j != a.joint:
        chain.append(j)
        j = ch.joints[j].parent
    if j != a.joint:
        return None  # b is not below a along the body: any pose can turn the line
    movers = chain[1:] + [a.joint]  # each rotates b about a...
    if np.linalg.norm(b.offset) > 0 and b.joint != a.joint:
        movers.append(b.joint)  # ...and b's own joint, when b is not at its start
    if any(ch.joints[m].n_coords for m in movers):
        return None
    bone = bone_name(ch, c.a, c.b)
    parent = ch.joints[a.joint].parent
    while parent >= 0 and not ch.joints[parent].n_coords:
        parent = ch.joints[parent].parent
    instead = ""
    if parent >= 0:
        start = joint_name(ch, ch.joints[parent].name)
        instead = f"; give the direction of the bone from the {start} instead"
    return (
        f"the {bone} cannot turn on its own (it is rigid in the motion-capture data "
        f"the prior learned from){instead}"
    )


# --- residuals -----------------------------------------------------------------------------


class Feedback:
    """Residuals of a constraint set at a pose, fast enough for every mouse move of a
    drag (the body points are compiled once per version of the set)."""

    def __init__(self, ch: Character) -> None:
        self.ch = ch
        self._key: tuple | None = None
        self._points: K.PointSet | None = None
        self._index: dict[str, tuple[int, ...]] = {}
        self._names: dict[str, str] = {}

    def _compile(self, cset: ConstraintSet) -> list[Constraint]:
        """Body points and names, made again only when the constraints' structure
        changes (a drag moves a target and bumps the set's version at every move)."""
        cons = list(cset)
        key = (id(cset), tuple((c.id, c.kind, c.source, str(c.points())) for c in cons))
        key += (tuple(r.get("id") for r in cset.sketches),)
        if key == self._key:
            return cons
        pts, index, where = [], {}, {}
        for c in cons:
            ids = []
            for p in c.points():
                bp = resolve_point(self.ch, p, c.label)
                k = (bp.joint, *np.round(bp.offset, 12).tolist())
                if k not in where:
                    where[k] = len(pts)
                    pts.append(bp)
                ids.append(where[k])
            index[c.id] = tuple(ids)
        self._points = K.compile_points(self.ch, pts or ["root"])
        self._index = index
        kinds = {r.get("id"): r.get("kind") for r in cset.sketches}
        self._names = {c.id: constraint_name(self.ch, c, kinds.get(c.source)) for c in cons}
        self._sketch = {c.id: c.source if c.source in kinds else None for c in cons}
        self._key = key
        return cons

    def residuals(self, cset: ConstraintSet, x: np.ndarray) -> list[Residual]:
        """Every constraint of ``cset`` (disabled ones too, level ``"off"``) at pose
        ``x``, in the set's order."""
        cons = self._compile(cset)
        P = K.point_positions(self.ch, np.asarray(x, float), self._points)
        pixels = {name: cam.project(P) for name, cam in cset.cameras.items()}  # once each
        out = []
        for c in cons:
            uv = pixels.get(c.camera) if c.screen else None
            value, ratio = _measure(c, P, uv, self._index[c.id])
            if value is None:  # a kind this module does not know: the solver's view
                ratio = _solver_ratio(self.ch, c, cset, x)
                value = ratio * c.sigma_value
            out.append(
                Residual(
                    c.id,
                    c.kind,
                    self._names[c.id],
                    value,
                    UNITS.get(c.kind, "σ-units"),
                    ratio,
                    level(ratio) if c.enabled else "off",
                    c.enabled,
                    self._sketch[c.id],
                )
            )
        return out


def _is_sketch(cset: ConstraintSet, source: str | None) -> bool:
    return source is not None and any(r.get("id") == source for r in cset.sketches)


def _measure(c: Constraint, P: np.ndarray, uv, idx) -> tuple[float | None, float]:
    """(value in the user's unit, |residual| / sigma); P: the body points in 3D, uv:
    their pixels in the constraint's camera."""
    s = c.sigma_value
    if isinstance(c, Point2D):
        t = c.target
        d = math.hypot(uv[idx[0], 0] - t[0], uv[idx[0], 1] - t[1])
        return d, d / s
    if isinstance(c, Point3D):  # pins too
        d = float(np.linalg.norm(P[idx[0]] - c.target))
        return 100.0 * d, d / s
    if isinstance(c, Distance2D):
        d = abs(float(np.hypot(*(uv[idx[0]] - uv[idx[1]]))) - float(c.distance))
        return d, d / s
    if isinstance(c, Distance3D):
        d = abs(float(np.linalg.norm(P[idx[0]] - P[idx[1]])) - float(c.distance))
        return 100.0 * d, d / s
    if isinstance(c, Orientation2D):
        v = uv[idx[1]] - uv[idx[0]]
        n = float(np.hypot(*v))
        cos = float(v @ c.direction) / n if n > 1e-12 else 0.0
        cos = min(1.0, max(-1.0, cos))
        return float(np.degrees(np.arccos(cos))), (1.0 - cos) / s
    return None, float("nan")


def _solver_ratio(ch: Character, c: Constraint, cset: ConstraintSet, x: np.ndarray) -> float:
    pb = Problem.compile(ch, [c], cset.cameras)
    r, _ = pb.residuals(np.asarray(x, float), jac=False)
    return float(np.linalg.norm(r))


def residuals(ch: Character, cset: ConstraintSet, x: np.ndarray) -> list[Residual]:
    """Every constraint's residual at pose ``x`` (see :class:`Feedback`)."""
    return Feedback(ch).residuals(cset, x)


def check_against_solver(ch: Character, cset: ConstraintSet, x: np.ndarray) -> float:
    """The largest difference between :func:`residuals`' ratios and the solver's own
    weighted residual norms, constraint by constraint (a consistency check)."""
    worst = 0.0
    for r in residuals(ch, cset, x):
        if not r.enabled:
            continue
        pb = Problem.compile(ch, [cset[r.id]], cset.cameras)
        rows, _ = pb.residuals(np.asarray(x, float), jac=False)
        worst = max(worst, abs(float(np.linalg.norm(rows)) - r.ratio))
    return worst


def energy_terms(solver, cset: ConstraintSet, x: np.ndarray) -> dict[str, float]:
    """The energy's terms at ``x`` (per constraint kind and ``prior``), as the solver
    sums them; the prior as its excess over the prior's most natural pose (its
    component means' lowest energy), so every bar starts at zero."""
    _, terms = solver.energy(cset, x)
    if "prior" in terms:
        terms["prior"] = terms["prior"] - cset.prior_weight * natural_prior_energy(solver)
    return terms


_NATURAL: dict[int, float] = {}


def natural_prior_energy(solver) -> float:
    """The lowest prior energy over the prior's component means (0 without a density)."""
    key = id(solver.prior)
    if key not in _NATURAL:
        best = 0.0
        means = getattr(solver.prior, "means_", None)
        if solver.has_density and means is not None and solver.prior_layout == "q":
            x = solver.ch.rest_pose()
            es = []
            for mu in np.asarray(means):
                xx = x.copy()
                xx[6:] = mu
                es.append(solver.prior_energy(xx))
            best = float(min(es))
        _NATURAL[key] = best
    return _NATURAL[key]
