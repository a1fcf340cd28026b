"""ASF/AMC (the CMU skeleton the character is derived from) onto the character.

Bone correspondence: each character joint reads its CMU bone's DOF values; the DOF
frames are the same ASF ``axis`` frames, so local rotations carry over unchanged and
only the proportions become the character's.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.geometry.rotations import axis_rotation
from core.mocap.asf import AsfSkeleton
from core.retarget.common import character_leg_length, project_joint, wrap_angle


def dof_rotation(dofs: list[str], values: np.ndarray) -> np.ndarray:
    """(F,3,3) rotation of ASF rotational dofs, first listed applied first (CMU: Rz Ry Rx)."""
    F = values.shape[0]
    R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
    for k, d in enumerate(dofs):
        if d.startswith("r"):
            R = axis_rotation("xyz".index(d[1]), values[:, k]) @ R
    return R


def amc_to_poses(asf: AsfSkeleton, values: dict[str, np.ndarray], ch: Character) -> np.ndarray:
    """Character poses (F, 6+D) from bound AMC values (see :func:`core.mocap.amc.bind_amc`).

    Bones absent from the AMC (a file may omit zero-DOF bones) count as zero rotation.
    """
    root = values["root"]
    F = root.shape[0]
    X = np.zeros((F, ch.n_pose))
    order = asf.root_order
    tcols = [order.index(c) for c in ("TX", "TY", "TZ")]
    # the subject's root path, scaled to the character's legs: the feet stay on the
    # floor and strides keep their proportion (raw, a short subject's feet would sink)
    X[:, :3] = root[:, tcols] * asf.metres_per_unit * leg_scale(asf, ch)
    rdofs = [c.lower() for c in order if c.startswith("R")]
    rcols = [i for i, c in enumerate(order) if c.startswith("R")]
    X[:, 3:6] = Rotation.from_matrix(dof_rotation(rdofs, root[:, rcols])).as_rotvec()
    for j, jt in enumerate(ch.joints):
        if jt.n_coords == 0:
            continue
        bone = asf.bones.get(jt.name)
        if bone is None:
            raise MocapFormatError(
                f"bone {jt.name!r} missing: only CMU-skeleton ASF files map onto the character",
                asf.source,
            )
        s = int(ch.coord_start[j]) + 6
        vals = values.get(jt.name)
        # the subject's DOF frame; CMU's ASF files all share the character's
        C = bone.axis_matrix(asf.angle_degrees)
        same_frame = np.allclose(C, jt.frame, atol=1e-6)
        if jt.kind == "ball" or (vals is not None and not same_frame):
            # A = C R C^T (ASF) = exp(C' v) Z (character)  ->  v = C'^T rotvec(A Z^T);
            # hinges and saddles of a subject whose axes differ go the same way
            if vals is None:
                A = np.broadcast_to(np.eye(3), (F, 3, 3))
            else:
                Cs = jt.frame if same_frame else C
                A = Cs @ dof_rotation(bone.dofs, vals) @ Cs.T
            X[:, s : s + jt.n_coords] = project_joint(ch, j, A)
        elif vals is not None:
            for k, a in enumerate(jt.axes):
                name = "r" + a
                if name in bone.dofs:
                    X[:, s + k] = wrap_angle(vals[:, bone.dofs.index(name)])
    return X


def leg_scale(asf: AsfSkeleton, ch: Character) -> float:
    """Character leg length over the subject's (thigh + shin, mean of both sides)."""
    try:
        subj = np.mean(
            [
                (asf.bones[f"{s}femur"].length + asf.bones[f"{s}tibia"].length)
                * asf.metres_per_unit
                for s in "lr"
            ]
        )
    except KeyError:
        return 1.0
    return float(character_leg_length(ch) / subj) if subj > 0 else 1.0
