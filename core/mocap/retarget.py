"""Bring motion from other skeletons onto the character.

* ASF/AMC (the CMU skeleton the character is derived from): bone correspondence.
  Each character joint reads its CMU bone's DOF values; the DOF frames are the
  same ASF ``axis`` frames, so local rotations carry over unchanged and only the
  proportions become the character's.
* BVH from other skeletons (CMU's MotionBuilder-friendly and Daz-friendly
  conversions, or any BVH with a joint map): world-space matching. Each character
  bone takes the world *direction* of its source bone (from the source's joint
  positions, exact), and the *twist* about that direction from the source's world
  orientation, calibrated once on the converter's reference frame (frame 1,
  where both skeletons stand in a T-pose). Character joints with no source of
  their own (the Daz figure has one neck joint for the character's two, two
  spine joints for three) share their chain's rotation evenly. The resulting
  world rotations are projected onto each joint's DOFs.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from core.errors import MocapFormatError
from core.mocap.asf import AsfSkeleton
from core.rotations import axis_rotation
from core.skeleton import Character

# --- ASF/AMC -------------------------------------------------------------------------


def _dof_rotation(dofs: list[str], values: np.ndarray) -> np.ndarray:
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
    X[:, :3] = root[:, tcols] * asf.metres_per_unit
    rdofs = [c.lower() for c in order if c.startswith("R")]
    rcols = [i for i, c in enumerate(order) if c.startswith("R")]
    X[:, 3:6] = Rotation.from_matrix(_dof_rotation(rdofs, root[:, rcols])).as_rotvec()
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
        if vals is None:
            continue
        if jt.kind == "ball":
            R = _dof_rotation(bone.dofs, vals)
            X[:, s : s + 3] = Rotation.from_matrix(R).as_rotvec()
        else:
            for k, a in enumerate(jt.axes):
                name = "r" + a
                if name in bone.dofs:
                    X[:, s + k] = vals[:, bone.dofs.index(name)]
    return X
