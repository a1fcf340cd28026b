"""Turning a joint by hand (the 3D view's arrow keys, ``Posing.rotate_joint``): the
turned pose, the ``orientation3d`` constraint that keeps it, and the pelvis hold for a
turn on too few clicks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from core.annotate.joints import below, joint_label
from core.annotate.placement import HOLD_ID
from core.body import kinematics as K
from core.body.joint_fit import fit_coordinates
from core.body.skeleton import Character
from core.errors import ConstraintError
from core.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix
from core.solve.constraints import ConstraintSet, Fixed, Orientation3D


def turned_pose(
    ch: Character, x: np.ndarray, name: str, axis: Sequence[float], degrees: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint ``name`` of pose ``x`` turned by ``degrees`` about the world direction
    ``axis`` through it: (the pose with the joint's own coordinates turned as far as
    they can, the turn (3, 3), the joint's turned world orientation (3, 3)). Refused
    (:class:`ConstraintError`) for a rigid joint, a zero or non-finite axis or angle."""
    j = ch.joint_index(name)
    jt = ch.joints[j]
    if jt.kind == "rigid":
        raise ConstraintError(
            f"the {joint_label(ch, name)} cannot turn: it is rigid in this character (the "
            "motion capture it was learned from never moves it); turn the joint above it"
        )
    a = np.asarray(axis, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise ConstraintError(f"turn axis: expected a non-zero 3D direction, got {axis!r}")
    if not np.isfinite(degrees):
        raise ConstraintError(f"turn angle: expected a number of degrees, got {degrees!r}")
    _, W = K.world_transforms(ch, x)
    turn = rotvec_to_matrix(a / np.linalg.norm(a) * np.radians(degrees))
    x1 = x.copy()
    if jt.kind == "free":
        x1[3:6] = matrix_to_rotvec(turn @ W[0])
    else:
        s = ch.coords_of(name)
        A = W[jt.parent].T @ turn @ W[j]
        x1[6 + s.start : 6 + s.stop] = fit_coordinates(ch, j, A, x[6:][s])
    # the frame is asked to turn; what the joint cannot do itself (a hinge about
    # another axis, past a limit) the joints above it do, as the solver finds
    return x1, turn, turn @ W[j]


def keep_turn(
    ch: Character, cset: ConstraintSet, name: str, turn: np.ndarray, target: np.ndarray
) -> str:
    """The joint's ``orientation3d`` at ``target`` (its own from a turn before,
    changed and enabled, or a new one); orientations given to joints below it turn
    with it (``turn``), as the bones below do. Returns the constraint's id."""
    j = ch.joint_index(name)
    mine = None
    for c in list(cset):
        if not isinstance(c, Orientation3D):
            continue
        k = c.joint_index(ch)
        if k == j:
            mine = c.id
        elif below(ch, k, j):  # carried along, as the bones below are
            cset.update(c.id, rotation=turn @ np.asarray(c.rotation))
    if mine is None:
        return cset.add(Orientation3D(joint=name, rotation=target))
    cset.update(mine, rotation=target, enabled=True)
    return mine


def pelvis_held(ch: Character, cset: ConstraintSet, x: np.ndarray) -> ConstraintSet:
    """A copy of ``cset``'s enabled constraints (cameras, proportions, sketches kept)
    with the pelvis held where pose ``x`` has it, in place and, unless the user turned
    the root, in orientation: on too few clicks an orientation alone would otherwise be
    met by turning the whole body."""
    held = cset.copy()
    for c in list(held):
        if not c.enabled:
            held.remove(c.id)
    pelvis = K.point_positions(ch, x, K.compile_points(ch, ["pelvis"]))[0]
    held.add(Fixed(point="pelvis", target=pelvis, id=HOLD_ID + "pelvis"))
    if not any(isinstance(c, Orientation3D) and c.joint_index(ch) == 0 for c in held):
        W0 = K.world_transforms(ch, x)[1][0]
        held.add(Orientation3D(joint="root", rotation=W0, id=HOLD_ID + "root"))
    return held
