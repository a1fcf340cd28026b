"""Mirroring a photo's constraints with its pose: what Mirror pose, Mirror limb and
Swap left/right clicks do to the constraint set (the poses themselves are
:mod:`core.body.mirror`'s). Each function rewrites the set in place; the
:class:`~core.annotate.posing.Posing` methods make it one undoable edit and solve.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from core.annotate.clicks import CLICK_SOURCES, PHOTO
from core.annotate.joints import joint_label
from core.body import kinematics as K
from core.body import mirror
from core.body.skeleton import Character
from core.errors import ConstraintError
from core.solve import sketch as sk
from core.solve.constraints import (
    Constraint,
    ConstraintSet,
    Distance2D,
    Orientation2D,
    Orientation3D,
    Point2D,
    Point3D,
    resolve_point,
)


def screen_fields(
    ch: Character, cset: ConstraintSet, c: Constraint, x: np.ndarray, mirrored: bool
) -> dict:
    """New fields of a photo constraint so that it holds pose ``x`` as it is: its
    body points (on the other side when ``mirrored``) and its pixel target, 2D
    distance or direction read off ``x``."""
    names = {f: getattr(c, f) for f in c.point_fields}
    if mirrored:
        names = {f: mirror.mirror_body_point(ch, p) for f, p in names.items()}
    cam = cset.cameras[c.camera]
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


def mirror_constraints(
    ch: Character, cset: ConstraintSet, x1: np.ndarray, S: np.ndarray, c0: np.ndarray
) -> int:
    """Mirror pose's constraints, for the mirrored pose ``x1`` (reflection ``S`` about
    ``c0``): a click goes to the other side's body point, at the pixel where ``x1`` has
    it (a bone direction and a 2D distance likewise), a pin or 3D point to the other
    side's body point at the reflected place, a turned joint onto the other side's
    joint; a sketch becomes the plain constraints it made. Returns how many changed."""
    n = 0
    for c in list(cset):
        if c.screen:
            fields = screen_fields(ch, cset, c, x1, mirrored=True)
        elif isinstance(c, Point3D):  # and pins
            t = S @ (np.asarray(c.target, dtype=float) - c0) + c0
            fields = {"point": mirror.mirror_body_point(ch, c.point), "target": t}
        elif isinstance(c, Orientation3D):
            R = S @ np.asarray(c.rotation) @ mirror.S0
            fields = {"joint": mirror.mirror_body_point(ch, c.joint), "rotation": R}
        else:
            fields = {f: mirror.mirror_body_point(ch, getattr(c, f)) for f in c.point_fields}
        if c.source is not None and c.source not in CLICK_SOURCES:
            fields["source"] = None  # a sketch's: the stroke is dropped below
        cset.update(c.id, **fields)
        n += 1
    if cset.sketches:
        cset.sketches.clear()
    mirror_detector_ids(cset)
    return n


def limb_to_copy(ch: Character, selected: str | None) -> str:
    """The limb of the selected joint, which Mirror limb copies to the other side."""
    if selected is None:
        raise ConstraintError("select a joint of an arm or a leg first")
    limb = mirror.limb_of(ch, selected)
    if limb is None:
        raise ConstraintError(
            f"the {joint_label(ch, selected)} is on no arm or leg: select a "
            "joint of the limb to copy"
        )
    return limb


def mirrored_limb(ch: Character, x: np.ndarray, limb: str) -> tuple[str, set[int], np.ndarray]:
    """Mirror limb's pose: the other limb's name, its joints, and pose ``x`` with it
    posed as ``limb`` mirrored."""
    try:
        dest = mirror.mirror_limb_name(limb)
        joints = set(mirror.limb_joints(ch, dest))
    except KeyError as exc:
        raise ConstraintError(str(exc.args[0])) from None
    return dest, joints, mirror.mirror_limb(ch, x, limb)


def hold_limb(ch: Character, cset: ConstraintSet, joints: set[int], x1: np.ndarray) -> None:
    """Mirror limb's constraints: the limb of ``joints`` is held in its orientations in
    pose ``x1`` (``orientation3d``, replacing turns given to it before), its clicks move
    to where ``x1`` has its body points, and its pins and 3D points (which would pull it
    back) are disabled."""
    _, W1 = K.world_transforms(ch, x1)
    moving = [j for j in sorted(joints) if ch.joints[j].kind != "rigid"]

    def on_limb(c: Constraint) -> bool:
        return any(resolve_point(ch, p, c.label).joint in joints for p in c.points())

    for c in list(cset):
        if not on_limb(c):
            continue
        if isinstance(c, Orientation3D):
            cset.remove(c.id)
        elif c.screen:
            cset.update(c.id, **screen_fields(ch, cset, c, x1, mirrored=False))
        elif c.enabled:  # a pin or 3D point of the old limb: it would pull back
            cset.update(c.id, enabled=False)
    for j in moving:
        cset.add(Orientation3D(joint=ch.names[j], rotation=W1[j]))


def swap_sides(ch: Character, cset: ConstraintSet, x: np.ndarray) -> int:
    """Swap left/right clicks: every click, bone direction, 2D distance and limb sketch
    goes to the other side's body point at the same pixels (limb sketches re-derived on
    pose ``x``); 3D constraints stay. Returns how many constraints changed side."""
    n = 0
    sketch_ids = {r.get("id") for r in cset.sketches}
    for c in list(cset):
        if not c.screen or c.source in sketch_ids:
            continue
        fields = {f: mirror.mirror_body_point(ch, getattr(c, f)) for f in c.point_fields}
        if any(fields[f] != getattr(c, f) for f in fields):
            cset.update(c.id, **fields)
            n += 1
    for rec in [r for r in cset.sketches if r.get("kind") == "limb"]:
        sketch_as_limb(cset, rec, mirror.mirror_limb_name(rec["limb"]), x)
        n += 1
    mirror_detector_ids(cset)
    return n


def sketch_as_limb(cset: ConstraintSet, rec: dict, limb: str, x: np.ndarray) -> str:
    """A limb sketch (its record ``rec``) drawn again as ``limb``, with its stroke,
    camera, sigmas and id, its constraints derived on pose ``x``. Returns its id."""
    sk.remove_sketch(cset, rec["id"])
    return sk.add_limb_sketch(
        cset,
        rec["stroke"],
        rec.get("camera", PHOTO),
        limb,
        x=x,
        sigma_px=rec.get("sigma_px"),
        sigma_dir=rec.get("sigma_dir"),
        end_sigma_px=rec.get("end_sigma_px"),
        sketch_id=rec["id"],
    )


def mirror_detector_ids(cset: ConstraintSet) -> None:
    """A detector's click on an offset point is known by its id (``det-NAME``,
    :func:`core.annotate.clicks.landmark_of`): one moved to the other side gets the
    other side's id."""
    old = [
        c
        for c in cset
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
        cset.remove(cid)
    cset.extend(c2 for _, c2 in new)
