"""Bring motion from other skeletons onto the character.

* ASF/AMC (the CMU skeleton the character is derived from): bone correspondence.
  Each character joint reads its CMU bone's DOF values; the DOF frames are the
  same ASF ``axis`` frames, so local rotations carry over unchanged and only the
  proportions become the character's.
* BVH: posetrace's own exports and CMU's MotionBuilder-friendly conversion have
  the ASF's world-aligned frames, so their local rotations are the character's
  (projected onto each joint's DOFs). The Daz-friendly conversion (another figure)
  is matched in world space: each character bone turns as its source bone has
  turned since the converter's reference frame (frame 1, where both skeletons
  stand in a T-pose), ``W_char(f) = W_src(f) W_src(ref)^T W_char(T)``. Bone
  directions from the source's joint positions are not used: the Daz figure's
  joint centres are not collinear in its T-pose (the hand sits about 17 degrees
  in front of the forearm line, the knee is about 6 degrees bent), and matching
  directions instead left converted elbows never straighter than 22 degrees and
  knees 9 in any clip of subjects 12, 13, 60/61 and 94, against 4 and 1 degrees
  overall with rotation matching, as in AMC clips (tests/test_retarget.py).
  Character joints with no source of their own (the Daz figure has one neck joint
  for the character's two, two spine joints for three) share their chain's
  rotation evenly. The resulting world rotations are projected onto each joint's
  DOFs.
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
    # the subject's root path, scaled to the character's legs: the feet stay on the
    # floor and strides keep their proportion (raw, a short subject's feet would sink)
    X[:, :3] = root[:, tcols] * asf.metres_per_unit * leg_scale(asf, ch)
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
                A = Cs @ _dof_rotation(bone.dofs, vals) @ Cs.T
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


def character_leg_length(ch: Character) -> float:
    """Thigh + shin of the character (metres, mean of both sides)."""
    return float(
        np.mean(
            [
                np.linalg.norm(ch.joints[ch.joint_index(f"{s}tibia")].offset)
                + np.linalg.norm(ch.joints[ch.joint_index(f"{s}foot")].offset)
                for s in "lr"
            ]
        )
    )


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles into (-pi, pi]: an Euler angle of 200 degrees is the same rotation as
    -160, and a coordinate must not jump by 2 pi inside the data."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


# --- projection of local rotations onto the character's DOFs -------------------------


def project_local_rotations(ch: Character, A: np.ndarray) -> np.ndarray:
    """Joint coordinates q (F, D) closest to local rotations A (F, J, 3, 3).

    See :func:`project_joint` for each kind of joint.
    """
    q = np.zeros((A.shape[0], ch.n_coords))
    for j, jt in enumerate(ch.joints):
        if jt.n_coords:
            sl = ch.coords_of(jt.name)
            q[:, sl] = project_joint(ch, j, A[:, j])
    return q


def project_joint(ch: Character, j: int, Aj: np.ndarray) -> np.ndarray:
    """Coordinates (F, n) of joint j closest to its local rotations Aj (F, 3, 3).

    Ball: q = C^T rotvec(A). Hinge about a: the angle maximising tr(A^T R(a, th)),
    th = atan2(tr(A^T [a]x), tr(A^T (I - a a^T))). Saddle: intrinsic Euler angles of
    C^T A C in the DOF order (second axis outermost), the unused third angle dropped;
    of the two Euler solutions the one with the smaller third angle, so saddles
    beyond +-90 degrees come back exactly.
    """
    jt = ch.joints[j]
    if jt.kind == "ball":  # A = exp(C v) Z  ->  v = C^T rotvec(A Z^T)
        return Rotation.from_matrix(Aj @ jt.zero.T).as_rotvec() @ jt.frame
    if jt.kind == "hinge":
        a = jt.frame[:, "xyz".index(jt.axes)]
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        S = np.einsum("fij,ij->f", Aj, K)
        Cc = np.einsum("fij,ij->f", Aj, np.eye(3) - np.outer(a, a))
        return np.arctan2(S, Cc)[:, None]
    if jt.kind == "saddle":  # B = C^T A C = R_k2(th2) R_k1(th1) [R_k3(~0)]
        B = jt.frame.T @ Aj @ jt.frame
        k1, k2 = jt.axes[0].upper(), jt.axes[1].upper()
        k3 = ({"X", "Y", "Z"} - {k1, k2}).pop()
        ang = Rotation.from_matrix(B).as_euler(k2 + k1 + k3)
        # scipy keeps the middle angle in [-90, 90]; a saddle beyond that (data and
        # limits reach 200 degrees) is the other Tait-Bryan solution (a+180, 180-b, c+180):
        # take the one whose dropped third angle is smaller
        alt = ang + np.array([np.pi, 0.0, np.pi])
        alt[:, 1] = np.pi - ang[:, 1]
        alt = (alt + np.pi) % (2 * np.pi) - np.pi
        use = np.abs(alt[:, 2]) < np.abs(ang[:, 2])
        ang = np.where(use[:, None], alt, ang)
        return np.stack([ang[:, 1], ang[:, 0]], axis=1)
    return np.zeros((Aj.shape[0], 0))


def _slerp_world(Ra: np.ndarray, Rb: np.ndarray, t: float) -> np.ndarray:
    """Ra (Ra^T Rb)^t, batched: a rotation ``t`` of the way from Ra to Rb."""
    rel = Rotation.from_matrix(np.einsum("fji,fjk->fik", Ra, Rb)).as_rotvec()
    return Ra @ Rotation.from_rotvec(rel * t).as_matrix()


# --- BVH ---------------------------------------------------------------------------

#: The T-pose of CMU's BVH conversions (frame 1 of every MotionBuilder-friendly file):
#: local rotations in degrees, as (joint, axis, angle) on the character.
CMU_TPOSE: tuple[tuple[str, str, float], ...] = (
    ("lfemur", "z", -21.0),
    ("rfemur", "z", 21.0),
    ("lowerneck", "x", -16.0),
    ("upperneck", "x", 21.0),
    ("head", "x", 11.0),
    ("lhumerus", "z", -8.0),
    ("rhumerus", "z", 8.0),
)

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


def tpose(ch: Character) -> np.ndarray:
    """The character in CMU's conversion T-pose (legs vertical, arms level), x (6+D,)."""
    A = np.broadcast_to(np.eye(3), (1, ch.n_joints, 3, 3)).copy()
    for name, axis, deg in CMU_TPOSE:
        A[0, ch.joint_index(name)] = axis_rotation("xyz".index(axis), np.deg2rad(deg))
    x = ch.rest_pose()
    x[6:] = project_local_rotations(ch, A)[0]
    return x


def _world_from_local(ch: Character, A: np.ndarray) -> np.ndarray:
    W = np.empty_like(A)
    for j, jt in enumerate(ch.joints):
        W[:, j] = A[:, j] if jt.parent < 0 else W[:, jt.parent] @ A[:, j]
    return W


def _leading_reference_frames(motion) -> int:
    """Frames to drop at the start of a CMU conversion: the T-pose frame, and any
    all-zero frames right after it (07_12 has one)."""
    from core.mocap.bvh import cmu_reference_frame_likely

    if not cmu_reference_frame_likely(motion):
        return 0
    n = 1
    while n < motion.frames.shape[0] - 1 and not np.any(motion.frames[n]):
        n += 1
    return n


def bvh_to_poses(motion, ch: Character) -> tuple[np.ndarray, int]:
    """Character poses (F', 6+D) from a BVH and the index of the first frame kept.

    Recognised skeletons: posetrace's own export (joint names = the character's BVH
    names), CMU's MotionBuilder-friendly and Daz-friendly conversions. Anything else
    raises :class:`MocapFormatError` naming the file.
    """
    from core.mocap.bvh import bvh_local_transforms, bvh_world_transforms, cmu_conversion_kind

    sk = motion.skeleton
    names = list(sk.names)
    kind = cmu_conversion_kind(sk)
    own = [jt.bvh_name for jt in ch.joints]
    if all(n in names for n in own if n) and kind is None:
        kind = "posetrace"
    if kind is None:
        raise MocapFormatError(
            "unknown BVH skeleton (joints "
            + ", ".join(names[:6])
            + ", ...): supported are posetrace exports and CMU's MotionBuilder- and "
            "Daz-friendly conversions",
            motion.source,
        )
    first = 0 if kind == "posetrace" else _leading_reference_frames(motion)
    frames_all = motion.frames
    if frames_all.shape[0] - first < 1:
        raise MocapFormatError("no motion frames after the reference frame", motion.source)
    if kind in ("posetrace", "mb2"):
        bone_map = {jt.name: jt.bvh_name for jt in ch.joints} if kind == "posetrace" else MB2_MAP
        T, R = bvh_local_transforms(motion)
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
        scale = _unit_scale(motion, ch, kind)
        X[:, :3] = P[first:, root_src] * scale
        X[:, 3:6] = Rotation.from_matrix(A[:, 0]).as_rotvec()
        X[:, 6:] = project_local_rotations(ch, A)
        return X, first
    return _daz_to_poses(motion, ch, first), first


def _unit_scale(motion, ch: Character, kind: str) -> float:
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


def _daz_to_poses(motion, ch: Character, first: int) -> np.ndarray:
    """World-orientation retargeting, calibrated on the converter's reference frame:
    W_char(f) = W_src(f) W_src(ref)^T W_tpose (the world rotation each bone made since
    the T-pose is the same for both figures)."""
    from core.kinematics import forward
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
                target = _slerp_world(parent_delta, delta, share) @ WT[j]
            Wc[:, j] = target
        else:
            Wc[:, j] = Wc[:, jt.parent] @ (WT[jt.parent].T @ WT[j])  # rigid: keep T-pose
    # local rotations against the *projected* parent, so projection errors do not pile up
    X = np.zeros((F, ch.n_pose))
    A = np.empty_like(Wc)
    Wact = np.empty_like(Wc)
    for j, jt in enumerate(ch.joints):
        if jt.parent < 0:
            A[:, j] = Wc[:, j]
            Wact[:, j] = Wc[:, j]
            continue
        A[:, j] = np.einsum("fji,fjk->fik", Wact[:, jt.parent], Wc[:, j])
        if jt.n_coords:
            sl = ch.coords_of(jt.name)
            qj = project_joint(ch, j, A[:, j])
            X[:, 6 + sl.start : 6 + sl.stop] = qj
            Aj = _joint_rotation(ch, j, qj)
        else:
            Aj = np.broadcast_to(np.eye(3), A[:, j].shape)
        Wact[:, j] = Wact[:, jt.parent] @ Aj
    X[:, 3:6] = Rotation.from_matrix(Wc[:, 0]).as_rotvec()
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


def _joint_rotation(ch: Character, j: int, qj: np.ndarray) -> np.ndarray:
    """Local rotation (F,3,3) of joint j from its coordinates (F, n_coords)."""
    from core.kinematics import local_rotations_batch

    X = np.zeros((qj.shape[0], ch.n_pose))
    sl = ch.coords_of(ch.joints[j].name)
    X[:, 6 + sl.start : 6 + sl.stop] = qj
    return local_rotations_batch(ch, X)[:, j]
