"""Mirroring a pose left <-> right in the character's own frame.

The mirror is the reflection about the character's sagittal plane: the vertical plane
through the pelvis that contains its heading (where the pelvis faces, or, for a figure
lying down, the plane normal to its left-right axis). A vertical plane, so the mirrored
figure stands as the original does (a pelvis tilted to the left, under an upright
trunk, tilts to the right); mirroring about the pelvis' own tilted plane instead would
lean the whole mirrored figure over. In the rest pose every joint
frame is the world's and the body's left-right axis is world x (:mod:`core.body.skeleton`),
so with ``S0 = diag(-1, 1, 1)``:

* each joint's local rotation mirrors by conjugation, ``A' = S0 A S0``, and goes onto the
  mirrored joint (``lhumerus`` <-> ``rhumerus``; a joint of the spine onto itself), then
  is mapped back onto that joint's own coordinates (:func:`core.body.joint_fit.fit_coordinates`:
  exact for ball joints; the CMU hinges and saddles have mirrored axes, so exact too)
  and kept inside its limits;
* the pelvis keeps its place and heading; its lean and tilt mirror,
  ``W_root' = S W_root S0`` with ``S`` the world reflection about the sagittal plane.

Mirroring twice is the identity (up to the limits: a coordinate clipped to the other
side's limits stays clipped). Joint positions of the mirrored pose are the reflection
of the originals through the sagittal plane when the character is left/right
symmetric; the shipped character, averaged from 21 people, is not exactly (its left
and right bones differ by up to 6 mm), so there each mirrored joint is within the
accumulated difference of its chain (``tests/test_mirror.py`` measures both).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.joint_fit import fit_coordinates
from core.body.skeleton import LIMBS, Character
from core.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix

S0 = np.diag([-1.0, 1.0, 1.0])
#: Below this horizontal length of the pelvis' forward axis (it faces within ~12 degrees
#: of straight up or down: lying down) the heading is taken from its left-right axis.
HEADING_MIN = 0.2


def mirror_joint_name(ch: Character, name: str) -> str:
    """``lfemur`` <-> ``rfemur``; a joint of the middle (``root``, ``lowerback``) is
    its own mirror. The naming rule of the CMU skeleton (and :mod:`core.photo.plot`)."""
    if name.startswith("l") and not name.startswith("lower"):
        other = "r" + name[1:]
    elif name.startswith("r") and name != "root":
        other = "l" + name[1:]
    else:
        return name
    return other if other in ch.index else name


def mirror_landmark(name: str) -> str:
    """``left_wrist`` <-> ``right_wrist``; ``head``, ``pelvis`` are their own."""
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def mirror_body_point(ch: Character, p: Any) -> Any:
    """A body point of a constraint (a landmark, a joint, ``joint.mid``, or
    ``{"joint": ..., "offset": [x, y, z]}``) on the other side; same form as given."""
    from core.body.skeleton import LANDMARKS

    if isinstance(p, str):
        if p in LANDMARKS:
            return mirror_landmark(p)
        if "." in p:
            joint, where = p.split(".", 1)
            return f"{mirror_joint_name(ch, joint)}.{where}"
        return mirror_joint_name(ch, p)
    if isinstance(p, Mapping):
        off = S0 @ np.asarray(p.get("offset", (0.0, 0.0, 0.0)), dtype=float)
        return {"joint": mirror_joint_name(ch, str(p["joint"])), "offset": off.tolist()}
    joint, off = p
    return (mirror_joint_name(ch, str(joint)), tuple(S0 @ np.asarray(off, dtype=float)))


def joint_mirror_map(ch: Character) -> np.ndarray:
    """(J,) index of each joint's mirror."""
    return np.array([ch.index[mirror_joint_name(ch, n)] for n in ch.names])


def sagittal_reflection(ch: Character, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(S, c)``: the world reflection ``p -> S (p - c) + c`` about the character's
    sagittal plane in pose ``x`` (vertical, through the pelvis ``c``)."""
    W = rotvec_to_matrix(np.asarray(x[3:6], dtype=float))
    up = np.array([0.0, 1.0, 0.0])
    f, lat = W[:, 2], W[:, 0]  # the pelvis' forward and left axes (rest: +z, +x)
    fh, lh = f - (f @ up) * up, lat - (lat @ up) * up
    if np.linalg.norm(fh) > HEADING_MIN:
        n = np.cross(up, fh)
    else:  # lying on the back or the front: the heading is the left-right axis'
        n = lh
    n = n / np.linalg.norm(n)
    return np.eye(3) - 2.0 * np.outer(n, n), np.asarray(x[:3], dtype=float).copy()


def mirror_pose(ch: Character, x: np.ndarray, *, limits: bool = True) -> np.ndarray:
    """The pose mirrored left <-> right in the character's own frame (module doc)."""
    x = np.asarray(x, dtype=float)
    out = _mirror_joints(ch, x, x, range(ch.n_joints), limits)
    S, _ = sagittal_reflection(ch, x)
    W = rotvec_to_matrix(x[3:6])
    out[3:6] = _nearest_rotvec(matrix_to_rotvec(S @ W @ S0), x[3:6])
    return out


def _nearest_rotvec(r: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The rotation vector of the same rotation as ``r`` nearest ``ref`` (an angle near
    pi can be written from either side)."""
    theta = float(np.linalg.norm(r))
    if theta < 1e-9:
        return r
    other = r * (1.0 - 2.0 * np.pi / theta)
    return other if np.linalg.norm(other - ref) < np.linalg.norm(r - ref) else r


def limb_joints(ch: Character, limb: str) -> list[int]:
    """The joints of a limb (``left_arm``, ...): its root joint (shoulder or hip) and
    everything below it."""
    if limb not in LIMBS:
        raise KeyError(f"unknown limb {limb!r} (known: {', '.join(LIMBS)})")
    root = ch.joint_index(LIMBS[limb][0])
    return [j for j in range(ch.n_joints) if _is_under(ch, j, root)]


def limb_of(ch: Character, joint: str) -> str | None:
    """The limb a joint belongs to (``ltibia`` -> ``left_leg``), None for the trunk."""
    j = ch.joint_index(joint)
    for limb, (root, _, _) in LIMBS.items():
        if _is_under(ch, j, ch.joint_index(root)):
            return limb
    return None


def mirror_limb_name(limb: str) -> str:
    return mirror_landmark(limb)


def mirror_limb(ch: Character, x: np.ndarray, limb: str, *, limits: bool = True) -> np.ndarray:
    """``x`` with ``limb``'s local rotations copied, mirrored, onto the other limb
    (``left_arm`` posed as the right arm is); everything else unchanged."""
    x = np.asarray(x, dtype=float)
    return _mirror_joints(ch, x, x.copy(), limb_joints(ch, limb), limits)


def _is_under(ch: Character, j: int, root: int) -> bool:
    while j >= 0:
        if j == root:
            return True
        j = ch.joints[j].parent
    return False


def _mirror_joints(
    ch: Character, x: np.ndarray, out: np.ndarray, sources: Iterable[int], limits: bool
) -> np.ndarray:
    """``out`` with the mirror of every source joint's local rotation (from ``x``) set
    on the source's mirror joint."""
    out = np.array(out, dtype=float)
    A = K.local_rotations(ch, x)
    mirror = joint_mirror_map(ch)
    for j in sources:
        jt = ch.joints[j]
        if jt.kind in ("free", "rigid"):
            continue
        m = int(mirror[j])
        s = ch.coords_of(ch.names[m])
        q0 = out[6:][s]
        out[6 + s.start : 6 + s.stop] = fit_coordinates(ch, m, S0 @ A[j] @ S0, q0, limits=limits)
    return out


def mirror_poses(ch: Character, X: np.ndarray) -> np.ndarray:
    """Each pose of ``X`` (one per row) mirrored (:func:`mirror_pose`): left/right
    augmented training data for a prior (``posetrace eval --mirror-training``). About
    3 ms a pose."""
    X = np.asarray(X, dtype=float)
    return np.array([mirror_pose(ch, x) for x in X]).reshape(X.shape)
