"""BVH export of character poses (Blender, Maya, MotionBuilder) and clip conversion.

Every joint of the character is written, with three rotation channels (rigid
joints carry zeros), the root with three position channels, Y up, in centimetres
by default. Joint names are MotionBuilder-style (``Hips``, ``LeftUpLeg``...), the
naming HumanIK and Blender's importers map automatically.

Two rest poses (the skeleton's zero pose, what a tool shows before any frame):

* ``rest="cmu"``: the character's own rest, CMU's ASF rest (legs splayed about 20
  degrees, the root at the origin so the feet are about 90 cm below the floor at
  rest); the rotation channels are the character's local rotations.
* ``rest="tpose"``: the standard T-pose retargeting tools expect
  (:func:`core.retarget.retarget.standard_tpose`: legs straight down, arms level, facing
  +Z, Y up) with the root's OFFSET at hip height over the floor. Every offset is the
  character's turned into the T-pose, and every rotation the character's world
  rotation since the T-pose, so each frame's joint positions are the same as with
  ``"cmu"``. The root's position channels hold world positions (they *replace* the
  OFFSET, as Blender, bvhio and MotionBuilder read them; a reader that adds them would
  see the figure one hip height too high).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from core.body.kinematics import local_rotations_batch
from core.body.placement import place_on_floor
from core.body.skeleton import Character

UNITS = {"cm": 100.0, "m": 1.0}
RESTS = ("cmu", "tpose")


#: ``proportions`` of :func:`write_character_bvh`: the figure's own skeleton (its
#: scaled OFFSETs: Blender shows a figurine as a figurine) or the standard adult's
#: (the same joint rotations, for retargeting onto other characters).
PROPORTIONS = ("figure", "standard")
#: ``placement`` of :func:`write_character_bvh`: each pose stood on the floor over the
#: origin (its lowest point at y = 0: what Blender and retargeting tools expect), or
#: ``"camera"``: where it was solved, in the photo camera's world.
PLACEMENTS = ("floor", "camera")


def write_character_bvh(
    path: str | os.PathLike,
    ch: Character,
    X: np.ndarray,
    fps: float = 30.0,
    unit: str = "cm",
    rest: str = "cmu",
    proportions: str = "figure",
    placement: str = "camera",
) -> Path:
    """Write poses X (F, 6+D) or one pose (6+D,) as a BVH of the character (atomic);
    ``rest``: ``"cmu"`` or ``"tpose"`` (see the module docstring). ``placement``
    (:data:`PLACEMENTS`): ``"floor"`` stands each frame on the floor on its own (for
    photo poses: one photo's pose, or its alternatives), ``"camera"`` (the default, for
    clips) writes the root positions as they are.

    ``ch`` may be a scaled character (:func:`core.body.proportions.scaled_character`): its
    OFFSETs are written. ``proportions="standard"`` writes the standard character with
    the same joint rotations instead, the root positions scaled by the ratio of the
    pelvis heights (a figure standing on y = 0 still stands on it)."""
    from core.body.proportions import standard_of
    from core.mocap.bvh import write_bvh

    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != ch.n_pose:
        raise ValueError(f"poses must have {ch.n_pose} numbers, got {X.shape[1]}")
    if not np.all(np.isfinite(X)):
        raise ValueError("poses contain NaN or infinite values")
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {sorted(UNITS)}, got {unit!r}")
    if proportions not in PROPORTIONS:
        raise ValueError(f"proportions must be one of {PROPORTIONS}, got {proportions!r}")
    if proportions == "standard" and standard_of(ch) is not ch:
        std = standard_of(ch)
        X = X.copy()
        X[:, :3] *= std.rest_height() / ch.rest_height()
        ch = std
    if rest not in RESTS:
        raise ValueError(f"rest must be one of {', '.join(RESTS)}, got {rest!r}")
    if placement not in PLACEMENTS:
        raise ValueError(f"placement must be one of {PLACEMENTS}, got {placement!r}")
    if placement == "floor":
        X = place_on_floor(ch, X, whole_body=True)
    offsets = np.array([jt.offset for jt in ch.joints])
    bones = [jt.bone.copy() if not ch.children(j) else None for j, jt in enumerate(ch.joints)]
    if rest == "cmu":
        A = local_rotations_batch(ch, X)
        root_offset = None
    else:
        offsets, bones, A, root_offset = tpose_rest(ch, X, offsets, bones)
    if root_offset is not None:
        offsets = offsets.copy()
        offsets[0] = root_offset
    return write_bvh(
        path,
        names=[jt.bvh_name for jt in ch.joints],
        parents=ch.parents,
        offsets=offsets,
        end_sites=bones,
        root_positions=X[:, :3],
        local_rotations=A,
        frame_time=1.0 / fps,
        rotation_order="ZYX",
        unit_scale=UNITS[unit],
        zero_root_offset=root_offset is None,
    )


def tpose_rest(
    ch: Character, X: np.ndarray, offsets: np.ndarray, ends: list
) -> tuple[np.ndarray, list, np.ndarray, np.ndarray]:
    """Offsets, End Sites, local rotations (F, J, 3, 3) and root OFFSET of poses X on a
    skeleton whose zero pose is the standard T-pose.

    With W_T the character's world rotations in the T-pose: offset'_j = W_T(parent) offset_j,
    end'_j = W_T(j) end_j, world'_j(f) = W_j(f) W_T(j)^T, local' = world'(parent)^T world'_j.
    FK then gives p'_j = p'_parent + world'_parent offset'_j = p_parent + W_parent offset_j:
    the same positions. Only rotations come from the T-pose, so ``offsets`` and ``ends``
    may be any bone lengths (a scaled character's)."""
    from core.body.kinematics import forward, forward_batch_with_rotations
    from core.retarget.common import standard_tpose

    xt = standard_tpose(ch)
    fk = forward(ch, xt)
    WT = fk.rotations
    par = ch.parents
    off = np.array(
        [offsets[j] if par[j] < 0 else WT[par[j]] @ offsets[j] for j in range(ch.n_joints)]
    )
    new_ends = [None if e is None else WT[j] @ e for j, e in enumerate(ends)]
    _, W = forward_batch_with_rotations(ch, X)
    Wp = np.einsum("fjab,jcb->fjac", W, WT)  # W_j(f) W_T(j)^T
    A = np.empty_like(Wp)
    A[:, 0] = Wp[:, 0]
    for j in range(1, ch.n_joints):
        A[:, j] = np.einsum("fba,fbc->fac", Wp[:, par[j]], Wp[:, j])
    return off, new_ends, A, fk.positions[0].copy()
