"""The exact BVH path: posetrace's own exports and CMU's MotionBuilder-friendly
conversion.

Both have the ASF's world-aligned frames and rest geometry, so their local rotations
*are* the character's (projected onto each joint's DOFs): checked for CMU's files by
their joint names *and* their offsets (:func:`has_cmu_offsets`), for posetrace's by its
names and the character's rest offsets (:func:`has_character_rest`). Any other file
with those names goes through the general path (:mod:`core.retarget.foreign`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.retarget.common import character_leg_length, project_local_rotations

#: MotionBuilder-friendly conversion: same rest geometry and world-aligned frames as
#: the ASF, so BVH local rotations *are* the character's (checked: the knee's BVH
#: rotation axis equals the ASF hinge axis to 1e-12 on 06_13).
MB2_MAP: dict[str, str] = {
    "root": "Hips",
    "lfemur": "LeftUpLeg",
    "ltibia": "LeftLeg",
    "lfoot": "LeftFoot",
    "rfemur": "RightUpLeg",
    "rtibia": "RightLeg",
    "rfoot": "RightFoot",
    "lowerback": "LowerBack",
    "upperback": "Spine",
    "thorax": "Spine1",
    "lowerneck": "Neck",
    "upperneck": "Neck1",
    "head": "Head",
    "lclavicle": "LeftShoulder",
    "lhumerus": "LeftArm",
    "lradius": "LeftForeArm",
    "rclavicle": "RightShoulder",
    "rhumerus": "RightArm",
    "rradius": "RightForeArm",
}


def leading_reference_frames(motion) -> int:
    """Frames to drop at the start of a CMU conversion: the T-pose frame, and any
    all-zero frames right after it (07_12 has one)."""
    from core.mocap.bvh import cmu_reference_frame_likely

    if not cmu_reference_frame_likely(motion):
        return 0
    n = 1
    while n < motion.frames.shape[0] - 1 and not np.any(motion.frames[n]):
        n += 1
    return n


def has_character_rest(motion, ch: Character, tol_deg: float = 0.5) -> bool:
    """True when a file with the character's joint names has its rest offsets too
    (every offset along the character's, in any unit): local rotations carry over."""
    sk = motion.skeleton
    for jt in ch.joints[1:]:
        a = sk.offsets[sk.index(jt.bvh_name)]
        b = jt.offset
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        if nb < 1e-9 or na < 1e-12:
            if (nb < 1e-9) != (na < 1e-12):
                return False
            continue
        if np.dot(a, b) / (na * nb) < np.cos(np.deg2rad(tol_deg)):
            return False
    return True


def unit_scale(motion, ch: Character, kind: str) -> float:
    """Metres per BVH unit for the root path. CMU MotionBuilder files hold a subject's
    own proportions: scale by the legs (character thigh + shin over the subject's, as
    for ASF/AMC, so the feet stay on the floor). posetrace exports say nothing of
    their unit: infer cm/m/mm/inch from the thigh length."""
    sk = motion.skeleton
    if kind == "mb2":
        legs = []
        for a, b in (("LeftLeg", "LeftFoot"), ("RightLeg", "RightFoot")):
            legs.append(
                np.linalg.norm(sk.offsets[sk.index(a)]) + np.linalg.norm(sk.offsets[sk.index(b)])
            )
        src_leg = float(np.mean(legs))
        if src_leg <= 0:
            raise MocapFormatError("zero-length legs: cannot scale the root path", motion.source)
        return character_leg_length(ch) / src_leg
    j = ch.joint_index("ltibia")
    thigh_char = float(np.linalg.norm(ch.joints[j].offset))
    src = sk.index(ch.joints[j].bvh_name)
    thigh_src = float(np.linalg.norm(sk.offsets[src]))
    if thigh_src <= 0:
        raise MocapFormatError("zero-length thigh: cannot infer the unit", motion.source)
    ratio = thigh_char / thigh_src
    # snap to the usual units when close (cm, m, mm, inch)
    for unit in (0.01, 1.0, 0.001, 0.0254):
        if abs(ratio / unit - 1) < 0.35:
            return unit
    return ratio


#: CMU's conversions keep the ASF's limb directions (its legs splayed about 20 degrees,
#: its arms level): within 0.07 degrees of the character's in all 24 subjects' ASF
#: files. Another skeleton with CMU's joint names is not CMU's past this (degrees).
CMU_LIMB_TOLERANCE_DEG = 3.0
_CMU_LIMBS = ("LeftLeg", "LeftFoot", "RightLeg", "RightFoot", "LeftForeArm", "RightForeArm")


def has_cmu_offsets(motion, ch: Character) -> bool:
    """True when a file with CMU's MotionBuilder names has CMU's limbs too: the offsets
    of the knees, ankles and elbows along the character's (any unit), so its local
    rotations are the character's. A capture from another lab that uses CMU's names
    (legs straight down in its rest, other local frames) is not."""
    sk = motion.skeleton
    by_name = {jt.bvh_name: jt for jt in ch.joints}
    cos_tol = np.cos(np.deg2rad(CMU_LIMB_TOLERANCE_DEG))
    for n in _CMU_LIMBS:
        if n not in sk.names or n not in by_name:
            return False
        a, b = sk.offsets[sk.index(n)], by_name[n].offset
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        if na < 1e-12 or nb < 1e-12 or np.dot(a, b) / (na * nb) < cos_tol:
            return False
    return True


def exact_bvh_to_poses(motion, ch: Character, kind: str, first: int) -> np.ndarray:
    """Character poses (F - first, 6+D) of a posetrace export (``kind`` "posetrace") or a
    CMU MotionBuilder-friendly conversion ("mb2"): the local rotations copied."""
    from core.mocap.bvh import bvh_local_transforms, bvh_world_transforms

    names = list(motion.skeleton.names)
    bone_map = {jt.name: jt.bvh_name for jt in ch.joints} if kind == "posetrace" else MB2_MAP
    _, R = bvh_local_transforms(motion)
    P, _ = bvh_world_transforms(motion)
    F = R.shape[0] - first
    A = np.broadcast_to(np.eye(3), (F, ch.n_joints, 3, 3)).copy()
    for j, jt in enumerate(ch.joints):
        src = bone_map.get(jt.name)
        if src is None or src not in names or jt.n_coords == 0 and j != 0:
            continue
        A[:, j] = R[first:, names.index(src)]
    X = np.zeros((F, ch.n_pose))
    root_src = names.index(bone_map["root"])
    # BVH roots carry the world translation directly (position channels replace
    # the offset); our character's root is the same point
    X[:, :3] = P[first:, root_src] * unit_scale(motion, ch, kind)
    X[:, 3:6] = Rotation.from_matrix(A[:, 0]).as_rotvec()
    X[:, 6:] = project_local_rotations(ch, A)
    return X
