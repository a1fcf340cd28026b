"""CMU's Daz-friendly BVH conversion (another figure) onto the character.

Matched in world space: each character bone turns as its source bone has turned since
the converter's reference frame (frame 1, where both skeletons stand in a T-pose),
``W_char(f) = W_src(f) W_src(ref)^T W_char(T)``. Bone directions from the source's
joint positions are not used: the Daz figure's joint centres are not collinear in its
T-pose (the hand sits about 17 degrees in front of the forearm line, the knee is about
6 degrees bent), and matching directions instead left converted elbows never
straighter than 22 degrees and knees 9 in any clip of subjects 12, 13, 60/61 and 94,
against 4 and 1 degrees overall with rotation matching, as in AMC clips
(tests/test_retarget.py). Character joints with no source of their own (the Daz figure
has one neck joint for the character's two, two spine joints for three) share their
chain's rotation evenly. The resulting world rotations are projected onto each joint's
DOFs.
"""

from __future__ import annotations

import numpy as np

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.retarget.common import project_world_rotations, slerp_world, tpose

#: Daz/Poser-friendly conversion: character joint -> (source joint, share). The Daz
#: figure has two spine joints for the character's three and one neck joint for two;
#: a share of 0.5 puts a joint half-way (in world rotation) between its parent and
#: the source joint, the next joint takes the rest.
DAZ_MAP: dict[str, tuple[str, float]] = {
    "root": ("hip", 1.0),
    "lowerback": ("abdomen", 0.5),
    "upperback": ("abdomen", 1.0),
    "thorax": ("chest", 1.0),
    "lowerneck": ("neck", 0.5),
    "upperneck": ("neck", 1.0),
    "head": ("head", 1.0),
    "lclavicle": ("lCollar", 1.0),
    "lhumerus": ("lShldr", 1.0),
    "lradius": ("lForeArm", 1.0),
    "rclavicle": ("rCollar", 1.0),
    "rhumerus": ("rShldr", 1.0),
    "rradius": ("rForeArm", 1.0),
    "lfemur": ("lThigh", 1.0),
    "ltibia": ("lShin", 1.0),
    "lfoot": ("lFoot", 1.0),
    "rfemur": ("rThigh", 1.0),
    "rtibia": ("rShin", 1.0),
    "rfoot": ("rFoot", 1.0),
}


def daz_to_poses(motion, ch: Character, first: int) -> np.ndarray:
    """World-orientation retargeting, calibrated on the converter's reference frame:
    W_char(f) = W_src(f) W_src(ref)^T W_tpose (the world rotation each bone made since
    the T-pose is the same for both figures)."""
    from core.body.kinematics import forward
    from core.mocap.bvh import bvh_world_transforms

    names = list(motion.skeleton.names)
    for src, _share in DAZ_MAP.values():
        if src not in names:
            raise MocapFormatError(f"Daz-friendly BVH without joint {src!r}", motion.source)
    P, Ws = bvh_world_transforms(motion)
    ref = 0 if first > 0 else None
    if ref is None:
        raise MocapFormatError("Daz-friendly BVH without its reference frame", motion.source)
    Tx = tpose(ch)
    WT = forward(ch, Tx).rotations  # (J,3,3) character world rotations in the T-pose
    F = Ws.shape[0] - first
    Wc = np.broadcast_to(np.eye(3), (F, ch.n_joints, 3, 3)).copy()
    for j, jt in enumerate(ch.joints):
        if jt.name in DAZ_MAP:
            src, share = DAZ_MAP[jt.name]
            s = names.index(src)
            delta = Ws[first:, s] @ Ws[ref, s].T
            target = delta @ WT[j]
            if share < 1.0:
                parent_delta = Wc[:, jt.parent] @ WT[jt.parent].T
                target = slerp_world(parent_delta, delta, share) @ WT[j]
            Wc[:, j] = target
        else:
            Wc[:, j] = Wc[:, jt.parent] @ (WT[jt.parent].T @ WT[j])  # rigid: keep T-pose
    X = project_world_rotations(ch, Wc)
    # translation: the source's hip-joint midpoint, scaled by leg length, then back to
    # the character's root along the pelvis
    li, ri = names.index("lThigh"), names.index("rThigh")
    ls, lf = names.index("lShin"), names.index("lFoot")
    leg_src = np.linalg.norm(P[ref, ls] - P[ref, li]) + np.linalg.norm(P[ref, lf] - P[ref, ls])
    pT = forward(ch, Tx).positions
    cl, cr = ch.joint_index("lfemur"), ch.joint_index("rfemur")
    ck, ca = ch.joint_index("ltibia"), ch.joint_index("lfoot")
    leg_char = np.linalg.norm(pT[ck] - pT[cl]) + np.linalg.norm(pT[ca] - pT[ck])
    scale = leg_char / leg_src
    mid_src = 0.5 * (P[first:, li] + P[first:, ri]) * scale
    root_from_mid = WT[0].T @ (pT[0] - 0.5 * (pT[cl] + pT[cr]))  # in the root's frame
    X[:, :3] = mid_src + np.einsum("fij,j->fi", Wc[:, 0], root_from_mid)
    return X
