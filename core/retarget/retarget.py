"""Bring motion from other skeletons onto the character: the entry points.

One module per pipeline, this one choosing between them and re-exporting what other
modules import:

* ASF/AMC, bone correspondence: :mod:`core.retarget.asf_amc`;
* BVH, posetrace's own exports and CMU's MotionBuilder-friendly conversion, local
  rotations copied: :mod:`core.retarget.exact`;
* BVH, CMU's Daz-friendly conversion: :mod:`core.retarget.daz`;
* BVH of any other skeleton, joints by name and world rotations calibrated on a rest:
  :mod:`core.retarget.foreign` (the rest pose: :mod:`core.retarget.rest`);
* shared: projecting rotations onto the character's joints, its T-poses:
  :mod:`core.retarget.common`.
"""

from __future__ import annotations

import numpy as np

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.retarget.asf_amc import amc_to_poses, dof_rotation, leg_scale
from core.retarget.common import (
    CMU_TPOSE,
    character_leg_length,
    project_joint,
    project_local_rotations,
    project_world_rotations,
    slerp_world,
    standard_tpose,
    tpose,
    wrap_angle,
)
from core.retarget.daz import DAZ_MAP, daz_to_poses
from core.retarget.exact import (
    MB2_MAP,
    exact_bvh_to_poses,
    has_character_rest,
    has_cmu_offsets,
    leading_reference_frames,
)
from core.retarget.foreign import (
    CHAR_LIMBS,
    CHAR_NECK,
    CHAR_TORSO,
    foreign_bvh_to_poses,
    unit_guess,
    zero_pose_geometry,
)
from core.retarget.rest import REST_LIMITS, zero_pose

__all__ = [
    "CHAR_LIMBS",
    "CHAR_NECK",
    "CHAR_TORSO",
    "CMU_TPOSE",
    "DAZ_MAP",
    "MB2_MAP",
    "REST_LIMITS",
    "amc_to_poses",
    "bvh_to_poses",
    "character_leg_length",
    "dof_rotation",
    "foreign_bvh_to_poses",
    "has_cmu_offsets",
    "leg_scale",
    "project_joint",
    "project_local_rotations",
    "project_world_rotations",
    "slerp_world",
    "standard_tpose",
    "tpose",
    "unit_guess",
    "wrap_angle",
    "zero_pose",
    "zero_pose_geometry",
]


def bvh_to_poses(
    motion,
    ch: Character,
    *,
    joint_map=None,
    rest_frame: int | str | None = None,
    info: dict | None = None,
) -> tuple[np.ndarray, int]:
    """Character poses (F', 6+D) from a BVH and the index of the first frame kept.

    posetrace's own exports (joint names = the character's BVH names) with the
    character's rest offsets and CMU's MotionBuilder-friendly conversion (CMU's names
    *and* limb offsets: :func:`~core.retarget.exact.has_cmu_offsets`) map local rotations
    exactly; CMU's Daz-friendly conversion (with its reference frame) goes by world
    rotations since its T-pose frame. Every other skeleton (another lab's with CMU's
    names too) goes through :func:`~core.retarget.foreign.foreign_bvh_to_poses`: joints
    found by name (:mod:`core.retarget.schemes`, or ``joint_map``, a
    :class:`~core.retarget.schemes.JointMap`), checked for a human body and its sides,
    calibrated on a checked rest (``rest_frame``: a frame index, ``"offsets"`` for the
    skeleton's zero pose, or None: the zero pose or frame 0 when either is a T- or A-pose,
    else derived from the offsets and the motion). ``info`` (a dict) receives what was
    recognised (scheme, roles, ignored and unmapped joints, the rest and the calibration's
    report, up axis, unit, ``warnings``). Frame 0 calibrated on is dropped only when it is
    a calibration frame the motion does not go on from. A skeleton that cannot be mapped
    raises :class:`MocapFormatError` naming the file and the reason.
    """
    from core.mocap.bvh import cmu_conversion_kind

    sk = motion.skeleton
    names = list(sk.names)
    kind = None if joint_map is not None or rest_frame is not None else cmu_conversion_kind(sk)
    other_lab = None  # CMU's names on another skeleton: the general path
    if kind == "mb2" and not has_cmu_offsets(motion, ch):
        kind, other_lab = None, "CMU's MotionBuilder names with other offsets (not CMU's own)"
    elif kind == "daz" and leading_reference_frames(motion) == 0:
        kind, other_lab = None, "Daz names without CMU's reference frame (not CMU's own)"
    own = [jt.bvh_name for jt in ch.joints]
    if kind is None and joint_map is None and all(n in names for n in own if n):
        # posetrace's own export: exact local rotations when its rest is the character's
        if cmu_conversion_kind(sk) is None and has_character_rest(motion, ch):
            kind = "posetrace"
    if kind is None:
        from core.retarget.schemes import map_skeleton

        sm = map_skeleton(names, motion.source, joint_map)
        up = joint_map.up if joint_map is not None else None
        if joint_map is None and all(n in names for n in own if n):
            sm.scheme, up = "posetrace", "y"  # our own export, with another rest: Y up
        inf: dict = {} if info is None else info
        straight = joint_map.straight_limbs if joint_map is not None else False
        sides_given = joint_map is not None and any(
            r.startswith(("left_", "right_")) for r in joint_map.roles
        )
        X = foreign_bvh_to_poses(
            motion,
            ch,
            sm,
            rest_frame=rest_frame,
            info=inf,
            up=up,
            straight_limbs=straight,
            sides_given=sides_given,
        )
        if other_lab:
            inf["note"] = other_lab
        first = int(inf.get("first_frame", 0))  # a calibration frame before the motion
        return X[first:], first
    if info is not None:
        info.update(
            scheme={"posetrace": "posetrace", "mb2": "cmu-mb2", "daz": "cmu-daz"}[kind],
            rest="the character's rest offsets" if kind == "posetrace" else "frame 0 (T-pose)",
        )
    first = 0 if kind == "posetrace" else leading_reference_frames(motion)
    frames_all = motion.frames
    if frames_all.shape[0] - first < 1:
        raise MocapFormatError("no motion frames after the reference frame", motion.source)
    if kind in ("posetrace", "mb2"):
        return exact_bvh_to_poses(motion, ch, kind, first), first
    return daz_to_poses(motion, ch, first), first
