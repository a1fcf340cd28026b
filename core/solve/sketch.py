"""Sketches -> constraints: the paper's limb and spine sketches on a :class:`ConstraintSet`.

A limb sketch is one stroke for an arm (upper arm + forearm) or a leg (thigh + shin).
:func:`core.solve.strokes.limb_from_stroke` finds the two bones' 2D directions and the joint
between them (elbow / knee); they become two :class:`Orientation2D` constraints (upper
bone: root joint -> middle joint, lower bone: middle joint -> tip joint) and, when the
stroke bends, one :class:`Point2D` on the middle joint.  A straight stroke gives the two
orientations only (both bones along it).  A spine sketch is a smooth curve on which
:func:`core.solve.strokes.spine_points` places the 4 spinal points by the bones' length
ratios: 4 :class:`Point2D` constraints.

Every constraint a sketch produces has ``source = sketch id`` and an id
``"<sketch id>.<role>"`` (``.upper``, ``.lower``, ``.joint``, optionally ``.root`` and
``.tip``; spine: ``.root``, ``.upperback``, ``.thorax``, ``.lowerneck``).  The sketch itself is a plain dict in ``cset.sketches`` (so it goes
through ``ConstraintSet.to_dict`` / ``from_dict`` untouched)::

    {"id": "sketch-1", "kind": "limb" | "spine", "algorithm": "limb/1",
     "camera": "photo", "limb": "left_arm",            # limb sketches only
     "limb_inferred": false,
     "stroke": [[x, y], ...],                          # raw, as drawn
     "root_hint": [x, y] | null,                       # what oriented the stroke
     "sigma_px": 4.0, "sigma_dir": 0.004,              # sigma_dir: limb sketches only
     "end_sigma_px": 8.0,                              # optional, see add_limb_sketch
     "constraints": ["sketch-1.upper", ...],           # derived constraint ids
     "derived": {...}}                                 # for display: joint, directions...

Loading trusts the stored constraints (``from_dict`` does not re-derive): a saved set
solves to the same pose whatever this module's version, keeps the user's edits to the
derived constraints, and ``core.solve.constraints`` does not depend on the stroke code.
:func:`rederive_sketches` re-derives on request (records of an older ``algorithm``, or
all with ``force``) from the raw stroke and the stored ``root_hint``.

Every function validates everything before it changes the set: a bad stroke raises
:class:`SketchError` and leaves the set exactly as it was.  Changes are announced by the
set's own signal (``added`` / ``removed`` per constraint) plus ``("sketch", sketch_id)``
whenever ``cset.sketches`` changes (a record can outlive its constraints).
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LIMBS, Character
from core.errors import ConstraintError, SketchError
from core.geometry.camera import PinholeCamera
from core.solve.constraints import Constraint, ConstraintSet, Orientation2D, Point2D
from core.solve.strokes import (
    check_points,
    cumulative_arc_length,
    limb_from_stroke,
    resample_polyline,
    spine_points,
)

LIMB_ALGORITHM = "limb/1"
SPINE_ALGORITHM = "spine/1"
ALGORITHMS = {"limb": LIMB_ALGORITHM, "spine": SPINE_ALGORITHM}

#: The 4 spinal points of a spine sketch, pelvis first.  ``core.body.skeleton.SPINE`` lists
#: ("root", "lowerback", "thorax", "lowerneck"), but in this character the root's bone
#: has zero length, so "lowerback" sits exactly on "root"; the upper back joint is the
#: second distinct point along the spine (3 bones of about 0.117 m each).
SPINE_JOINTS: tuple[str, ...] = ("root", "upperback", "thorax", "lowerneck")

#: Default sigmas of derived constraints: pixels for points, 1 - cos(angle) for
#: orientations.  Picked on held-out poses (core.evaluation.sketch.run_sketch_eval, n_test=60,
#: seed=1, a different draw from the reported seed 0): mean PA-MPJPE (cm, MFA) for
#: sigma_px 2 / 4 / 8 and orientation sigmas of 3 / 5 / 8 / 12 degrees:
#: 2 px: 8.13 8.17 8.65 8.36;  4 px: 8.78 7.85 8.06 8.20;  8 px: 8.96 8.97 8.35 8.27.
#: A flat optimum; prior weight 0.5 / 1 / 2 gave 8.08 / 7.85 / 7.83.
DEFAULT_SIGMA_PX = 4.0
DEFAULT_SIGMA_DIR = 1.0 - math.cos(math.radians(5.0))

#: A suggested sigma for the optional stroke-end constraints (``end_sigma_px``).  Mean
#: PA-MPJPE (cm, MFA) over 60 held-out poses for end sigmas 3 / 4 / 6 / 8 / 12 / 24 px:
#: 5.89 / 5.88 / 5.62 / 5.49 / 6.20 / 6.68; without the ends 7.85 (run_sketch_eval,
#: n_test=60, seed=1, variants={...}).
DEFAULT_END_SIGMA_PX = 8.0

#: Limb inference: the nearer stroke end must lie within this fraction of the limb's
#: length (in pixels at the limb root's depth) of the limb root's projection.
INFER_MAX_FRAC = 0.6
#: Added (in limb lengths) to a leg's distance when the stroke heads from the hip up the
#: torso, and the angle that counts as "up the torso". Chosen on the validation subjects
#: 16 94 127 135 (800 synthetic strokes, neutral hint pose): limb inferred right 0.931
#: without, 0.945 with (excluding such legs outright: 0.941 / 0.938 / 0.930 at 35 / 45 /
#: 60 degrees, and some raised thighs then fit no limb); test subjects 0.895 -> 0.928.
INFER_TORSO_PENALTY = 0.3
INFER_TORSO_DEG = 35.0

_ids = itertools.count(1)


# --- validation helpers -------------------------------------------------------------------


def _points(stroke: Any, name: str = "stroke") -> np.ndarray:
    """(N, 2) finite float copy (:func:`core.solve.strokes.check_points`); the stroke code
    checks extent and distinct points."""
    return check_points(stroke, name)


def _camera(cset: ConstraintSet, camera: str) -> PinholeCamera:
    cam = cset.cameras.get(camera)
    if cam is None:
        known = ", ".join(sorted(cset.cameras)) or "none"
        raise SketchError(f"field 'camera': unknown camera {camera!r} (known: {known})")
    return cam


def _sigma(value: Any, default: float, name: str) -> float:
    if value is None:
        return default
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SketchError(f"field '{name}': expected a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise SketchError(f"field '{name}': must be positive and finite, got {value!r}")
    return v


def _pose(ch: Character, x: Any) -> np.ndarray | None:
    if x is None:
        return None
    try:
        v = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SketchError(f"field 'x': expected a pose vector of {ch.n_pose} numbers") from None
    if v.shape != (ch.n_pose,) or not np.all(np.isfinite(v)):
        raise SketchError(f"field 'x': expected {ch.n_pose} finite numbers, got {v.size}")
    return v


def _limb(limb: Any) -> str:
    if not isinstance(limb, str) or limb not in LIMBS:
        raise SketchError(f"field 'limb': unknown limb {limb!r} (known: {', '.join(LIMBS)})")
    return str(limb)


def _project_joints(ch: Character, cam: PinholeCamera, x: np.ndarray, names: Sequence[str]):
    P = K.joint_positions(ch, x)[[ch.joint_index(n) for n in names]]
    uv, in_front = cam.project(P, return_in_front=True)
    return uv, P, in_front


def _root_hint(ch: Character, cam: PinholeCamera, x: np.ndarray | None, joint: str):
    """Pixel of the stroke's root joint in pose ``x`` (stored so a re-derivation orients
    the stroke as when it was drawn), or None without a pose or behind the camera."""
    if x is None:
        return None
    uv, _, in_front = _project_joints(ch, cam, x, [joint])
    return [float(v) for v in uv[0]] if in_front[0] else None


def _far_from_pose(ch, cam, x, limb: str, P: np.ndarray, hint) -> bool:
    """Whether both stroke ends are farther from the limb root's projection than
    :data:`INFER_MAX_FRAC` of the limb's length: the figure is not where the stroke is
    (a fresh photo), so the pose cannot tell the root end."""
    W = K.joint_positions(ch, x)[[ch.joint_index(n) for n in LIMBS[limb]]]
    length = float(np.linalg.norm(W[1] - W[0]) + np.linalg.norm(W[2] - W[1]))
    scale = cam.fx * length / max(float(cam.depth_of(W[0])), 1e-6)
    d = np.linalg.norm(P[[0, -1]] - np.asarray(hint, float), axis=1)
    return bool(d.min() > INFER_MAX_FRAC * scale)


def _unposed_root_hint(limb: str, P: np.ndarray) -> list[float]:
    """The root end of a limb stroke drawn where the figure is not: a leg's hip is the
    stroke's upper end (people stand; a foot above the hip is rare), an arm's
    shoulder the end drawn first."""
    if limb.endswith("_leg"):
        end = P[0] if P[0, 1] <= P[-1, 1] else P[-1]
    else:
        end = P[0]
    return [float(v) for v in end]


def _sketch_id(cset: ConstraintSet, sketch_id: str | None) -> str:
    return _new_sketch_id(cset) if sketch_id is None else _check_new_id(cset, sketch_id)


def _new_sketch_id(cset: ConstraintSet) -> str:
    used = {r.get("id") for r in cset.sketches if isinstance(r, dict)}
    used |= {c.source for c in cset if c.source}
    while True:
        sid = f"sketch-{next(_ids)}"
        if sid not in used and not any(c.id.startswith(sid + ".") for c in cset):
            return sid


def _check_new_id(cset: ConstraintSet, sid: Any) -> str:
    if not isinstance(sid, str) or not sid:
        raise SketchError(f"field 'sketch_id': expected a non-empty string, got {sid!r}")
    if any(isinstance(r, dict) and r.get("id") == sid for r in cset.sketches):
        raise SketchError(f"field 'sketch_id': a sketch {sid!r} already exists")
    return sid


# --- limb inference ----------------------------------------------------------------------


def infer_limb(
    ch: Character, cam: PinholeCamera, stroke: Any, x: Any, max_frac: float = INFER_MAX_FRAC
) -> str:
    """The limb whose root joint (shoulder / hip) projects nearest one of the stroke's
    ends in pose ``x``; the limb's tip and middle are not used because the sketch is
    meant to move them.  Raises SketchError when the nearer end is farther than
    ``max_frac`` of that limb's length (in pixels at its root's depth) from its root.

    A leg whose stroke heads from the hip up the torso pays a penalty
    (:data:`INFER_TORSO_PENALTY`): that is an arm drawn from a hand resting on the hip.
    ``posetrace eval --sketch`` (200 held-out poses, noisy strokes, the current pose
    being the neutral pose on the true root) measured 0.929 correct (0.889 without the
    penalty); most misses left are left/right arms seen from the side.  The application
    should let the user pick the limb (``limb=``) or correct it."""
    P = _points(stroke)
    xv = _pose(ch, x)
    if xv is None:
        raise SketchError("limb: not given, and no pose 'x' to infer it from")
    ends = P[[0, -1]]
    s = cumulative_arc_length(P)
    # where the stroke heads from each end: the point a quarter of its length in
    heads = [P[int(np.searchsorted(s, 0.25 * s[-1]))], P[int(np.searchsorted(s, 0.75 * s[-1]))]]
    best: tuple[float, str] | None = None
    report = []
    J = K.joint_positions(ch, xv)  # one FK for every limb and the torso check
    for name, chain in LIMBS.items():
        W = J[[ch.joint_index(n) for n in chain]]
        uv, in_front = cam.project(W, return_in_front=True)
        if not in_front[0]:
            continue
        length = float(np.linalg.norm(W[1] - W[0]) + np.linalg.norm(W[2] - W[1]))
        scale = cam.fx * length / max(float(cam.depth_of(W[0])), 1e-6)
        dist = np.linalg.norm(ends - uv[0], axis=1)
        k = int(np.argmin(dist))
        d = float(dist[k])
        report.append(f"{name} {d:.0f} px")
        cost = d
        if name.endswith("_leg") and _runs_up_the_torso(ch, cam, J, name, ends[k], heads[k]):
            # most likely an arm drawn from a hand that rests near the hip: a leg only
            # if no arm fits (a raised thigh does head that way)
            cost += INFER_TORSO_PENALTY * scale
        if d <= max_frac * scale and (best is None or cost < best[0]):
            best = (cost, name)
    if best is None:
        raise SketchError(
            "stroke: far from every limb (nearest stroke end to each limb root: "
            + (", ".join(report) or "every limb behind the camera")
            + "): draw from a shoulder or hip, or pick the limb"
        )
    return best[1]


def _runs_up_the_torso(ch, cam, J, leg: str, start, head, max_deg: float = INFER_TORSO_DEG) -> bool:
    """Whether a stroke starting at ``start`` (at the hip) heads up the body towards the
    same side's shoulder (``J``: the pose's joint positions): no thigh is drawn so, but
    an arm stroke begun at a hand resting on the hip is."""
    side = leg.split("_")[0]
    hip, shoulder = LIMBS[leg][0], LIMBS[f"{side}_arm"][0]
    uv, front = cam.project(
        J[[ch.joint_index(hip), ch.joint_index(shoulder)]], return_in_front=True
    )
    if not front.all():
        return False
    a = np.asarray(head, float) - np.asarray(start, float)
    b = uv[1] - uv[0]
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-9 or nb < 1e-9:
        return False
    return float(a @ b) / (na * nb) > np.cos(np.radians(max_deg))


# --- derivation (pure: no change to the set) -------------------------------------------------


def _derive_limb(rec: dict, ch: Character, cameras: dict) -> list[Constraint]:
    """Constraints of a limb record; fills rec['derived'] and rec['constraints']."""
    sid, limb, cam_name = rec["id"], rec["limb"], rec["camera"]
    root, mid, tip = LIMBS[limb]
    ls = limb_from_stroke(rec["stroke"], n_bones=2, root_hint=rec.get("root_hint"))
    common = {"camera": cam_name, "source": sid}
    cons: list[Constraint] = [
        Orientation2D(
            a=root,
            b=mid,
            direction=ls.directions[0],
            sigma=rec["sigma_dir"],
            id=f"{sid}.upper",
            **common,
        ),
        Orientation2D(
            a=mid,
            b=tip,
            direction=ls.directions[1],
            sigma=rec["sigma_dir"],
            id=f"{sid}.lower",
            **common,
        ),
    ]
    if not ls.straight:
        cons.append(
            Point2D(point=mid, target=ls.joint, sigma=rec["sigma_px"], id=f"{sid}.joint", **common)
        )
    ends = None
    if rec.get("end_sigma_px") is not None:
        ends = _end_targets(rec["stroke"], ls)
        for role, joint, target in (("root", root, ends[0]), ("tip", tip, ends[1])):
            cons.append(
                Point2D(
                    point=joint,
                    target=target,
                    sigma=rec["end_sigma_px"],
                    id=f"{sid}.{role}",
                    **common,
                )
            )
    rec["derived"] = {
        "straight": bool(ls.straight),
        "joint": None if ls.joint is None else [float(v) for v in ls.joint],
        "directions": [[float(v) for v in d] for d in ls.directions],
        "reversed": bool(ls.reversed),
        "bend_deg": float(ls.bend_deg),
        "method": ls.method,
        "segments": [[[float(v) for v in s.start], [float(v) for v in s.end]] for s in ls.segments],
    }
    if ends is not None:
        rec["derived"]["ends"] = [[float(v) for v in e] for e in ends]
    rec["constraints"] = [c.id for c in cons]
    _validate(cons, ch, cameras)
    return cons


def _end_targets(stroke: Any, ls) -> tuple[np.ndarray, np.ndarray]:
    """Root and tip targets: the stroke's root and tip ends projected onto the root
    bone's and the tip bone's fitted lines (drops a pen hook's sideways offset)."""
    if ls.straight:
        c = resample_polyline(stroke, n=256).mean(axis=0)
        lines = ((c, ls.directions[0]), (c, ls.directions[0]))
    else:
        lines = ((ls.joint, ls.directions[0]), (ls.joint, ls.directions[1]))
    out = []
    for (c, u), p in zip(lines, (ls.start, ls.end), strict=True):
        out.append(c + float((p - c) @ u) * u)
    return out[0], out[1]


def spine_bone_lengths(ch: Character) -> np.ndarray:
    """3D distances between consecutive :data:`SPINE_JOINTS` (pose independent)."""
    P = K.joint_positions(ch, ch.neutral_pose())[[ch.joint_index(n) for n in SPINE_JOINTS]]
    return np.linalg.norm(np.diff(P, axis=0), axis=1)


def _derive_spine(rec: dict, ch: Character, cameras: dict) -> list[Constraint]:
    sid = rec["id"]
    pts = spine_points(rec["stroke"], spine_bone_lengths(ch), root_hint=rec.get("root_hint"))
    cons: list[Constraint] = [
        Point2D(
            point=j,
            target=p,
            camera=rec["camera"],
            sigma=rec["sigma_px"],
            source=sid,
            id=f"{sid}.{j}",
        )
        for j, p in zip(SPINE_JOINTS, pts, strict=True)
    ]
    rec["derived"] = {"points": [[float(v) for v in p] for p in pts]}
    rec["constraints"] = [c.id for c in cons]
    _validate(cons, ch, cameras)
    return cons


def _validate(cons: list[Constraint], ch: Character, cameras: dict) -> None:
    try:
        for c in cons:
            c.validate(ch, cameras)
    except ConstraintError as exc:
        raise SketchError(str(exc)) from None


_DERIVE = {"limb": _derive_limb, "spine": _derive_spine}


def _commit(cset: ConstraintSet, rec: dict, cons: list[Constraint]) -> str:
    """Append the record, add its constraints (atomically), announce it."""
    clash = [c.id for c in cons if c.id in cset]
    if clash:
        raise SketchError(f"sketch {rec['id']!r}: constraint id(s) {', '.join(clash)} already used")
    cset.sketches.append(rec)
    try:
        cset.extend(cons)
    except ConstraintError as exc:
        cset.sketches.pop()
        raise SketchError(f"sketch {rec['id']!r}: {exc}") from None
    cset.changed.emit("sketch", rec["id"])
    return rec["id"]


# --- public API --------------------------------------------------------------------------


def add_limb_sketch(
    cset: ConstraintSet,
    stroke: Any,
    camera: str = "photo",
    limb: str | None = None,
    x: Any = None,
    sigma_px: float | None = None,
    sigma_dir: float | None = None,
    *,
    end_sigma_px: float | None = None,
    sketch_id: str | None = None,
    unposed: bool = False,
) -> str:
    """Add a limb sketch; returns its id.

    ``limb``: "left_arm", "right_arm", "left_leg", "right_leg", or None to infer it
    from pose ``x`` (:func:`infer_limb`).  With ``x`` the stroke end nearer the limb
    root's projection is taken as the root end; without ``x`` the drawing order is
    (draw from shoulder/hip outwards).  ``sigma_px``: the joint's Point2D sigma (px);
    ``sigma_dir``: the orientations' sigma in Orientation2D units, 1 - cos(angle).

    ``end_sigma_px`` (default None: the paper's constraints only) also pins the limb's
    root and tip joints to the stroke's ends (projected onto the fitted bone lines)
    with this sigma: ids ``.root`` and ``.tip``.  It removes the depth / scale freedom
    of orientation-only limbs (``posetrace eval --sketch``: "sketch_with_ends").

    ``unposed``: pose ``x`` is not fitted to the photo yet (no clicks): it cannot tell
    the root end, nor can it when both ends are far from the limb's root; then a leg's
    root is the stroke's upper end and an arm's the end drawn first.
    """
    ch = cset.figure  # the photo's figure: its own bone lengths
    cam = _camera(cset, camera)
    P = _points(stroke)
    xv = _pose(ch, x)
    inferred = limb is None
    limb = infer_limb(ch, cam, P, xv) if inferred else _limb(limb)
    hint = _root_hint(ch, cam, xv, LIMBS[limb][0])
    if hint is not None and (unposed or _far_from_pose(ch, cam, xv, limb, P, hint)):
        hint = _unposed_root_hint(limb, P)
    rec = {
        "id": _sketch_id(cset, sketch_id),
        "kind": "limb",
        "algorithm": LIMB_ALGORITHM,
        "camera": camera,
        "limb": limb,
        "limb_inferred": inferred,
        "stroke": P.tolist(),
        "root_hint": hint,
        "sigma_px": _sigma(sigma_px, DEFAULT_SIGMA_PX, "sigma_px"),
        "sigma_dir": _sigma(sigma_dir, DEFAULT_SIGMA_DIR, "sigma_dir"),
    }
    if end_sigma_px is not None:
        rec["end_sigma_px"] = _sigma(end_sigma_px, DEFAULT_END_SIGMA_PX, "end_sigma_px")
    cons = _derive_limb(rec, ch, cset.cameras)
    return _commit(cset, rec, cons)


def add_spine_sketch(
    cset: ConstraintSet,
    curve: Any,
    camera: str = "photo",
    x: Any = None,
    sigma_px: float | None = None,
    *,
    sketch_id: str | None = None,
) -> str:
    """Add a spine sketch (pelvis -> neck base); returns its id.  With pose ``x`` the
    curve end nearer the pelvis's projection is the pelvis end; without, the drawing
    order is (draw from the pelvis up)."""
    ch = cset.figure  # the photo's figure: its own bone lengths
    cam = _camera(cset, camera)
    P = _points(curve, "spine stroke")
    xv = _pose(ch, x)
    hint = _root_hint(ch, cam, xv, SPINE_JOINTS[0])
    rec = {
        "id": _sketch_id(cset, sketch_id),
        "kind": "spine",
        "algorithm": SPINE_ALGORITHM,
        "camera": camera,
        "stroke": P.tolist(),
        "root_hint": hint,
        "sigma_px": _sigma(sigma_px, DEFAULT_SIGMA_PX, "sigma_px"),
    }
    cons = _derive_spine(rec, ch, cset.cameras)
    return _commit(cset, rec, cons)


def get_sketch(cset: ConstraintSet, sketch_id: str) -> dict:
    for r in cset.sketches:
        if isinstance(r, dict) and r.get("id") == sketch_id:
            return r
    raise SketchError(f"no sketch with id {sketch_id!r}")


def sketch_constraints(cset: ConstraintSet, sketch_id: str) -> list[Constraint]:
    """The constraints a sketch produced (those still in the set)."""
    return [c for c in cset if c.source == sketch_id]


def remove_sketch(cset: ConstraintSet, sketch_id: str) -> dict:
    """Remove a sketch's record and every constraint it produced; returns the record."""
    rec = get_sketch(cset, sketch_id)
    cset.remove_source(sketch_id)
    cset.sketches.remove(rec)
    cset.changed.emit("sketch", sketch_id)
    return rec


def _checked_record(rec: Any, i: int, cset: ConstraintSet) -> dict:
    """A copy of a stored record with its fields checked (names the field at fault)."""
    where = f"sketches[{i}]"
    if not isinstance(rec, dict):
        raise SketchError(f"{where}: expected an object, got {type(rec).__name__}")
    r = copy.deepcopy(rec)
    for f in ("id", "kind", "camera", "stroke", "sigma_px"):
        if f not in r:
            raise SketchError(f"{where}: missing field '{f}'")
    if not isinstance(r["kind"], str) or r["kind"] not in _DERIVE:
        raise SketchError(f"{where}: field 'kind': unknown sketch kind {r['kind']!r:.60}")
    if r["kind"] == "limb":
        if "limb" not in r or "sigma_dir" not in r:
            raise SketchError(f"{where}: a limb sketch needs fields 'limb' and 'sigma_dir'")
        try:
            _limb(r["limb"])
            r["sigma_dir"] = _sigma(r["sigma_dir"], DEFAULT_SIGMA_DIR, "sigma_dir")
            if r.get("end_sigma_px") is not None:
                r["end_sigma_px"] = _sigma(r["end_sigma_px"], DEFAULT_END_SIGMA_PX, "end_sigma_px")
        except SketchError as exc:
            raise SketchError(f"{where}: {exc}") from None
    try:
        _camera(cset, r["camera"])
        r["sigma_px"] = _sigma(r["sigma_px"], DEFAULT_SIGMA_PX, "sigma_px")
        r["stroke"] = _points(r["stroke"], "field 'stroke'").tolist()
        hint = r.get("root_hint")
        if hint is not None:
            h = np.asarray(hint, dtype=float)
            if h.shape != (2,) or not np.all(np.isfinite(h)):
                raise SketchError(f"field 'root_hint': expected [x, y], got {hint!r}")
    except (SketchError, TypeError, ValueError) as exc:
        raise SketchError(f"{where}: {exc}") from None
    return r


def checked_records(records: Any, cset: ConstraintSet) -> list[dict]:
    """Checked copies of stored sketch records (what loading a constraint set does):
    every field, and ids unique; raises SketchError naming the record and field."""
    if not isinstance(records, list):
        raise SketchError("field 'sketches' must be a list")
    out = [_checked_record(r, i, cset) for i, r in enumerate(records)]
    seen: set = set()
    for i, r in enumerate(out):
        if not isinstance(r["id"], str) or not r["id"]:
            raise SketchError(f"sketches[{i}]: field 'id': expected a non-empty string")
        if r["id"] in seen:
            raise SketchError(f"sketches[{i}]: field 'id': {r['id']!r} is used twice")
        seen.add(r["id"])
    return out


def rederive_sketches(cset: ConstraintSet, force: bool = False) -> list[str]:
    """Re-derive the constraints of sketches made by an older algorithm (all with
    ``force``) from their raw strokes; returns the ids re-derived.

    The stored ``root_hint`` orients the stroke as when it was drawn.  A derived
    constraint that keeps its id keeps the user's ``enabled`` and ``sigma``.  All
    sketches are derived before anything changes: one bad record raises SketchError
    and leaves the set as it was.
    """
    plan = []
    for i, rec in enumerate(cset.sketches):
        r = _checked_record(rec, i, cset)
        if not force and r.get("algorithm") == ALGORITHMS[r["kind"]]:
            continue
        r["algorithm"] = ALGORITHMS[r["kind"]]
        try:
            cons = _DERIVE[r["kind"]](r, cset.figure, cset.cameras)
        except SketchError as exc:
            raise SketchError(f"sketches[{i}] ({r['id']}): {exc}") from None
        for c in cons:
            if c.id in cset and cset[c.id].source == r["id"]:
                old = cset[c.id]
                c.enabled, c.sigma = old.enabled, old.sigma
            elif c.id in cset:
                raise SketchError(f"sketches[{i}] ({r['id']}): constraint id {c.id!r} is taken")
        plan.append((i, r, cons))
    for i, r, cons in plan:
        cset.remove_source(r["id"])
        cset.sketches[i] = r
        cset.extend(cons)
        cset.changed.emit("sketch", r["id"])
    return [r["id"] for _, r, _ in plan]


__all__ = [
    "ALGORITHMS",
    "DEFAULT_END_SIGMA_PX",
    "DEFAULT_SIGMA_DIR",
    "DEFAULT_SIGMA_PX",
    "SPINE_JOINTS",
    "add_limb_sketch",
    "add_spine_sketch",
    "checked_records",
    "get_sketch",
    "infer_limb",
    "rederive_sketches",
    "remove_sketch",
    "sketch_constraints",
    "spine_bone_lengths",
]
