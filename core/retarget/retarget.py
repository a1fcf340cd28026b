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

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.geometry.rotations import axis_rotation
from core.mocap.asf import AsfSkeleton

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


def slerp_world(Ra: np.ndarray, Rb: np.ndarray, t: float) -> np.ndarray:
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
    character's rest offsets and CMU's MotionBuilder-friendly conversion map local
    rotations exactly; CMU's Daz-friendly conversion goes by world rotations since
    its T-pose frame. Every other skeleton (and posetrace exports with a T-pose rest)
    goes through :func:`foreign_bvh_to_poses`: joints found by name
    (:mod:`core.retarget.schemes`, or ``joint_map``, a :class:`~core.retarget.schemes.JointMap`),
    world rotations calibrated on a rest pose (``rest_frame``: a frame index, ``"offsets"``
    for the skeleton's zero pose, or None to find the T-/A-pose). ``info`` (a dict)
    receives what was recognised (scheme, roles, ignored and unmapped joints, rest
    frame, up axis, unit). A rest pose found (or given) as frame 0 is a calibration
    frame, not motion: it is dropped, as CMU's reference frames are. A skeleton that
    cannot be mapped raises
    :class:`MocapFormatError` naming the file and the missing parts.
    """
    from core.mocap.bvh import bvh_local_transforms, bvh_world_transforms, cmu_conversion_kind

    sk = motion.skeleton
    names = list(sk.names)
    kind = None if joint_map is not None or rest_frame is not None else cmu_conversion_kind(sk)
    own = [jt.bvh_name for jt in ch.joints]
    if kind is None and joint_map is None and all(n in names for n in own if n):
        # posetrace's own export: exact local rotations when its rest is the character's
        if cmu_conversion_kind(sk) is None and _has_character_rest(motion, ch):
            kind = "posetrace"
    if kind is None:
        from core.retarget.schemes import map_skeleton

        sm = map_skeleton(names, motion.source, joint_map)
        up = joint_map.up if joint_map is not None else None
        if joint_map is None and all(n in names for n in own if n):
            sm.scheme, up = "posetrace", "y"  # our own export, with another rest: Y up
        inf: dict = {} if info is None else info
        straight = joint_map.straight_limbs if joint_map is not None else False
        X = foreign_bvh_to_poses(
            motion, ch, sm, rest_frame=rest_frame, info=inf, up=up, straight_limbs=straight
        )
        if inf.get("rest_frame") == 0 and len(X) > 1:  # a T-pose frame before the motion
            return X[1:], 1
        return X, 0
    if info is not None:
        info.update(
            scheme={"posetrace": "posetrace", "mb2": "cmu-mb2", "daz": "cmu-daz"}[kind],
            rest="the character's rest offsets" if kind == "posetrace" else "frame 0 (T-pose)",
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


def _has_character_rest(motion, ch: Character, tol_deg: float = 0.5) -> bool:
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


def project_world_rotations(ch: Character, Wc: np.ndarray) -> np.ndarray:
    """Poses (F, 6+D), translation zero, closest to world rotations Wc (F, J, 3, 3).

    Each joint's local rotation is taken against its parent as *projected* (what
    the parent's coordinates can make), so projection errors do not pile up along
    a chain; rigid joints follow their parent."""
    F = Wc.shape[0]
    X = np.zeros((F, ch.n_pose))
    Wact = np.empty_like(Wc)
    for j, jt in enumerate(ch.joints):
        if jt.parent < 0:
            Wact[:, j] = Wc[:, j]
            continue
        if jt.n_coords:
            A = np.einsum("fji,fjk->fik", Wact[:, jt.parent], Wc[:, j])
            sl = ch.coords_of(jt.name)
            qj = project_joint(ch, j, A)
            X[:, 6 + sl.start : 6 + sl.stop] = qj
            Wact[:, j] = Wact[:, jt.parent] @ _joint_rotation(ch, j, qj)
        else:
            Wact[:, j] = Wact[:, jt.parent]
    X[:, 3:6] = Rotation.from_matrix(Wc[:, 0]).as_rotvec()
    return X


def _joint_rotation(ch: Character, j: int, qj: np.ndarray) -> np.ndarray:
    """Local rotation (F,3,3) of joint j from its coordinates (F, n_coords)."""
    from core.body.kinematics import local_rotations_batch

    X = np.zeros((qj.shape[0], ch.n_pose))
    sl = ch.coords_of(ch.joints[j].name)
    X[:, 6 + sl.start : 6 + sl.stop] = qj
    return local_rotations_batch(ch, X)[:, j]


# --- BVH of any skeleton: joints by name, world rotations calibrated on a rest pose ------

#: The character's chains the foreign spine and neck are spread over (root -> head).
CHAR_TORSO: tuple[str, ...] = ("lowerback", "upperback", "thorax")
CHAR_NECK: tuple[str, ...] = ("lowerneck", "upperneck")
#: Character joint -> (role of its source joint, role of the joint its bone points to).
CHAR_LIMBS: dict[str, tuple[str, str]] = {
    f"{c}{part}": (f"{side}_{role}", f"{side}_{towards}")
    for side, c in (("left", "l"), ("right", "r"))
    for part, role, towards in (
        ("humerus", "upperarm", "forearm"),
        ("radius", "forearm", "hand"),
        ("femur", "thigh", "shin"),
        ("tibia", "shin", "foot"),
        ("foot", "foot", "toe"),
    )
}
#: What counts as a T- or A-pose when the rest is looked for (degrees): knees and
#: elbows straight, legs along the spine, arms out sideways, from straight down (A-pose,
#: 30) to a little above level (T-pose, 90; 115 at most).
REST_LIMITS: dict[str, float] = {
    "knee_bend": 15.0,
    "leg_from_down": 25.0,
    "elbow_bend": 25.0,
    "arm_from_down_min": 30.0,
    "arm_from_down_max": 115.0,
    "arm_from_side": 50.0,
}


def standard_tpose(ch: Character) -> np.ndarray:
    """The character in the standard T-pose most tools expect, x (6+D,).

    The rest geometry (arms level, spine and head upright, every local rotation the
    identity) with the legs turned straight down from the hips (the ASF rest splays
    them about 20 degrees), facing +Z, Y up, the lowest point of the feet on the floor
    (y = 0) and so the root at hip height. Only rotations are chosen here: the same
    function gives the T-pose of a character with other bone lengths.
    """
    from core.body.kinematics import forward

    x = ch.rest_pose()
    x[:3] = 0.0
    P = forward(ch, x).positions
    A = np.broadcast_to(np.eye(3), (1, ch.n_joints, 3, 3)).copy()
    for hip, ankle in (("lfemur", "lfoot"), ("rfemur", "rfoot")):
        j = ch.joint_index(hip)
        leg = P[ch.joint_index(ankle)] - P[j]
        A[0, j] = _swing(leg, np.array([0.0, -1.0, 0.0]))
    x[6:] = project_local_rotations(ch, A)[0]
    fk = forward(ch, x)
    ends = fk.positions + np.einsum(
        "jab,jb->ja", fk.rotations, np.array([jt.bone for jt in ch.joints])
    )
    x[1] = -min(float(fk.positions[:, 1].min()), float(ends[:, 1].min()))
    return x


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a onto direction b (3, 3)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    s, c = np.linalg.norm(v), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    return Rotation.from_rotvec(v / s * np.arctan2(s, c)).as_matrix()


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) between direction arrays a and b (..., 3)."""
    c = np.clip(np.sum(_unit(a) * _unit(b), axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def _zero_pose(sk) -> np.ndarray:
    """Joint positions (J, 3) of a BVH skeleton with every channel at rest: the OFFSETs
    (what Blender shows as the armature's rest), whatever the position channels say."""
    P = np.zeros((sk.num_joints, 3))
    for j, p in enumerate(sk.parents):
        P[j] = sk.offsets[j] if p < 0 else P[p] + sk.offsets[j]
    return P


def _end_point(sk, Pref: np.ndarray, Wref: np.ndarray, j: int) -> list[np.ndarray]:
    """Candidate far ends of joint j's bone at the rest: its End Site and children."""
    out = [Pref[k] for k in sk.children(j)]
    if sk.end_sites[j] is not None:
        out.append(Pref[j] + Wref[j] @ sk.end_sites[j])
    return out


def _rest_measures(K: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """T-/A-pose measures (degrees) of candidate poses; K[role] is (C, 3) positions."""
    mid = 0.5 * (K["left_thigh"] + K["right_thigh"])
    up = _unit(K["head"] - mid)
    side = K["left_thigh"] - K["right_thigh"]
    side = _unit(side - np.sum(side * up, -1, keepdims=True) * up)
    keys = ("knee_bend", "leg_from_down", "elbow_bend", "arm_from_down", "arm_from_side")
    m: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for s, sign in (("left", 1.0), ("right", -1.0)):
        thigh, shin, foot = K[f"{s}_thigh"], K[f"{s}_shin"], K[f"{s}_foot"]
        m["knee_bend"].append(_angle(shin - thigh, foot - shin))
        m["leg_from_down"].append(_angle(foot - thigh, -up))
        ua, fa = K[f"{s}_upperarm"], K[f"{s}_forearm"]
        hand = K.get(f"{s}_hand")
        arm = (hand if hand is not None else fa) - ua
        if hand is not None:
            m["elbow_bend"].append(_angle(fa - ua, hand - fa))
        m["arm_from_down"].append(_angle(arm, -up))
        flat = arm - np.sum(arm * up, -1, keepdims=True) * up
        m["arm_from_side"].append(_angle(flat, sign * side))
    return {
        k: np.max(v, axis=0) if k != "arm_from_down" else np.stack(v) for k, v in m.items() if v
    }


def _rest_ok(m: dict[str, np.ndarray]) -> np.ndarray:
    ok = np.ones(m["knee_bend"].shape, dtype=bool)
    for k in ("knee_bend", "leg_from_down", "elbow_bend", "arm_from_side"):
        if k in m:
            ok &= m[k] <= REST_LIMITS[k]
    a = m["arm_from_down"]
    ok &= np.all(
        (a >= REST_LIMITS["arm_from_down_min"]) & (a <= REST_LIMITS["arm_from_down_max"]), 0
    )
    return ok


def _rest_problem(m: dict[str, np.ndarray], i: int) -> str:
    """Why candidate i is no T-/A-pose, in words."""
    words = {
        "knee_bend": "knees bent {:.0f} degrees",
        "leg_from_down": "legs {:.0f} degrees from straight down",
        "elbow_bend": "elbows bent {:.0f} degrees",
        "arm_from_side": "arms {:.0f} degrees from sideways",
    }
    out = [w.format(m[k][i]) for k, w in words.items() if k in m and m[k][i] > REST_LIMITS[k]]
    a = m["arm_from_down"][:, i]
    if np.any(a < REST_LIMITS["arm_from_down_min"]) or np.any(a > REST_LIMITS["arm_from_down_max"]):
        out.append("arms {:.0f}/{:.0f} degrees from straight down".format(*a))
    return ", ".join(out) or "a T- or A-pose"


def _pick_rest(
    motion, sm, P: np.ndarray, P0: np.ndarray, rest_frame
) -> tuple[int | None, str, dict]:
    """The rest: the zero pose (None) or a frame index, its description, its measures."""
    roles = ["hips", "head"] + [
        f"{s}_{p}"
        for s in ("left", "right")
        for p in ("thigh", "shin", "foot", "upperarm", "forearm", "hand")
    ]
    idx = {r: sm.joint(r) for r in roles if sm.joint(r) is not None}
    F = P.shape[0]
    if rest_frame is not None and rest_frame != "offsets":
        if isinstance(rest_frame, bool) or not isinstance(rest_frame, int | np.integer):
            raise MocapFormatError(
                f"--rest-frame must be a frame number or 'offsets', not {rest_frame!r}",
                motion.source,
            )
        if not 0 <= int(rest_frame) < F:
            raise MocapFormatError(
                f"--rest-frame {rest_frame}: the file has frames 0..{F - 1}", motion.source
            )
    cands = np.concatenate([P0[None], P], axis=0)  # candidate 0: the zero pose
    K = {r: cands[:, j] for r, j in idx.items()}
    m = _rest_measures(K)
    ok = _rest_ok(m)

    def kind(i: int) -> str:
        return "T-pose" if np.min(m["arm_from_down"][:, i]) >= 65.0 else "A-pose"

    def measures(i: int) -> dict:
        out = {k: round(float(v[i]), 1) for k, v in m.items() if k != "arm_from_down"}
        out["arm_from_down"] = [round(float(a), 1) for a in m["arm_from_down"][:, i]]
        return out

    if rest_frame == "offsets":
        return None, f"the skeleton's zero pose ({kind(0) if ok[0] else 'as given'})", measures(0)
    if rest_frame is not None:
        i = int(rest_frame) + 1
        return (
            int(rest_frame),
            f"frame {int(rest_frame)} ({kind(i) if ok[i] else 'as given'})",
            measures(i),
        )
    if ok[0]:
        return None, f"the skeleton's zero pose ({kind(0)})", measures(0)
    # the frame closest to an ideal T-pose among those that qualify
    score = sum(v for k, v in m.items() if k != "arm_from_down")
    score = score + 0.1 * np.abs(90.0 - m["arm_from_down"]).max(0)
    if ok[1:].any():
        i = int(np.argmin(np.where(ok, score, np.inf)[1:])) + 1
        return i - 1, f"frame {i - 1} ({kind(i)})", measures(i)
    i = int(np.argmin(score[1:])) + 1
    raise MocapFormatError(
        "no T-pose or A-pose to calibrate on: the skeleton's zero pose has "
        f"{_rest_problem(m, 0)}; the closest frame, {i - 1}, {_rest_problem(m, i)}. Give the "
        "frame where the figure stands in its T- or A-pose with --rest-frame N (0 is the "
        "first frame; 'offsets' for the zero pose)",
        motion.source,
    )


_TO_Y_UP = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # (x, y, z) -> (x, z, -y)
}


def _up_axis(P: np.ndarray, sm, P0: np.ndarray, up: str | None = None) -> tuple[str, np.ndarray]:
    """The file's up axis ('y' or 'z') and the rotation to Y up.

    Given, or from the motion: the head above the feet along +Z in most frames (the
    mean of head-minus-feet directions more than half along +Z) is a Z-up file (as
    Blender, 3ds Max and Unreal keep their scenes); when the motion does not say (a
    figure lying or crawling), the zero pose's head-above-hips direction decides;
    otherwise Y up. A Y-up clip whose figure lies with its head along +Z most of the
    time needs ``"up": "y"`` in a joint mapping file."""
    if up is not None:
        if up not in _TO_Y_UP:
            raise ValueError(f"up must be 'y' or 'z', not {up!r}")
        return up, _TO_Y_UP[up]
    feet = 0.5 * (P[:, sm.joint("left_foot")] + P[:, sm.joint("right_foot")])
    d = np.mean(_unit(P[:, sm.joint("head")] - feet), axis=0)
    if max(d[1], d[2]) < 0.5:  # the motion does not say: the zero pose
        d = _unit(P0[sm.joint("head")] - P0[sm.joint("hips")])
    return ("z", _TO_Y_UP["z"]) if d[2] > 0.5 and d[2] > d[1] else ("y", _TO_Y_UP["y"])


def _path_to(parents: np.ndarray, top: int, bottom: int) -> list[int] | None:
    """Joints from ``bottom`` up to ``top`` (inclusive, top first), or None if not below."""
    path, j = [], top
    while j >= 0:
        path.append(int(j))
        if j == bottom:
            return path[::-1]
        j = int(parents[j])
    return None


def _chain_plan(
    nodes: list[int],
    src_pos: np.ndarray,
    char_pos: np.ndarray,
) -> list[tuple]:
    """Spread a source chain over a character chain by arc length.

    ``nodes``: source joints from the chain's start to its end (the last only marks
    the end); ``src_pos`` their rest positions; ``char_pos`` the character chain's
    rest positions (one more than its bones). A character bone lying within one
    source bone takes that bone's turn; several character bones within one source
    bone share its turn evenly (``("share", joint, q, r)``: q/r of the way from the
    turn before them); a character bone across several source bones blends their
    turns by overlap (``("blend", [(joint, weight), ...])``; overlaps under 5% of the
    character bone are dropped: arc lengths along a bent chain and along the straight
    source bone across it differ a little).
    """

    def cum(pos: np.ndarray) -> np.ndarray:
        seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        c = np.concatenate([[0.0], np.cumsum(seg)])
        return c / c[-1] if c[-1] > 0 else c

    ts, tc = cum(src_pos), cum(char_pos)
    n_src = len(nodes) - 1
    blends = []
    for i in range(len(char_pos) - 1):
        a, b = tc[i], tc[i + 1]
        w = [max(0.0, min(b, ts[k + 1]) - max(a, ts[k])) for k in range(n_src)]
        tot = sum(w)
        if tot <= 0:  # a zero-length character bone: the source bone at its place
            k = int(np.clip(np.searchsorted(ts, a, side="right") - 1, 0, n_src - 1))
            blends.append([(nodes[k], 1.0)])
        else:  # overlaps under 5% are a straight source bone cutting the curve's corner
            keep = [(nodes[k], wk) for k, wk in enumerate(w) if wk / tot >= 0.05]
            tot = sum(wk for _, wk in keep)
            blends.append([(n, wk / tot) for n, wk in keep])
    plan, i = [], 0
    while i < len(blends):
        single = len(blends[i]) == 1
        r = 1
        while (
            single
            and i + r < len(blends)
            and len(blends[i + r]) == 1
            and blends[i + r][0][0] == blends[i][0][0]
        ):
            r += 1
        if single:
            plan += [("share", blends[i][0][0], q, r) for q in range(1, r + 1)]
        else:
            plan.append(("blend", blends[i]))
        i += r
    return plan


def _polyline_point(pos: np.ndarray, t: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    c = np.concatenate([[0.0], np.cumsum(seg)])
    if c[-1] <= 0:
        return pos[0].copy()
    t = float(np.clip(t, 0.0, 1.0)) * c[-1]
    k = int(np.clip(np.searchsorted(c, t, side="right") - 1, 0, len(seg) - 1))
    w = (t - c[k]) / seg[k] if seg[k] > 0 else 0.0
    return pos[k] + w * (pos[k + 1] - pos[k])


def _unit_guess(leg_file: float, leg_char: float) -> str:
    """The file's unit as the legs' length says (a report only: the root path is scaled
    by the legs whatever the unit). Legs from 0.45 to 1.6 times the character's count;
    where two units fit (a child in centimetres, an adult in inches) both are named."""
    r = leg_file / leg_char
    fits = [
        name
        for name, u in (("cm", 100.0), ("m", 1.0), ("mm", 1000.0), ("inch", 1 / 0.0254))
        if 0.45 < r / u < 1.6
    ]
    return " or ".join(fits) if fits else "unknown"


def foreign_bvh_to_poses(
    motion,
    ch: Character,
    sm=None,
    *,
    rest_frame: int | str | None = None,
    info: dict | None = None,
    up: str | None = None,
    straight_limbs: bool = False,
) -> np.ndarray:
    """Character poses (F, 6+D) from a BVH of any skeleton whose joints ``sm`` (a
    :class:`core.retarget.schemes.SkeletonMap`) names; every frame is kept.

    Calibration on a rest pose (the zero pose or a frame: :func:`_pick_rest`): the
    character's :func:`standard_tpose` is turned as a whole onto the source's rest
    (G, least squares over the directions from the hips to the hip joints, shoulders
    and head), then each bone is swung (the smallest rotation) onto the source bone's
    rest direction, W_cal. A character bone
    then turns in the world as its source bone turned since the rest:
    W_char(f) = W_src(f) W_src(rest)^T W_cal. Twist about a bone is the rest's, so a
    rest whose twists differ from the standard T-pose's (palms down, knees and feet
    forward) turns those bones by the difference. Spines and necks with another number
    of bones are spread by arc length (:func:`_chain_plan`); an upper arm or thigh split
    into twist segments takes the segment next to the elbow or knee. Hands, fingers,
    toes, clavicles and twist bones are not read (the character's are rigid). The root
    follows the source's hip joints, scaled by leg length (any unit). The world's up
    axis (``up``: "y" or "z"; None: from the motion, :func:`_up_axis`).
    ``straight_limbs``: take the rest's elbows and knees as straight (the forearm and
    shin calibrated along the upper arm and thigh) instead of at face value: for
    figures whose joint centres are not in line in their T-pose (Daz/Poser figures).
    """
    from core.body.kinematics import forward
    from core.mocap.bvh import bvh_world_transforms
    from core.retarget.schemes import map_skeleton

    sk = motion.skeleton
    if sm is None:
        sm = map_skeleton(list(sk.names), motion.source)
    F = motion.num_frames
    if F < 1:
        raise MocapFormatError("no motion frames", motion.source)
    P, W = bvh_world_transforms(motion)
    P0 = _zero_pose(sk)
    up, M = _up_axis(P, sm, P0, up)
    P = P @ M.T
    W = np.einsum("ab,fjbc->fjac", M, W)
    P0 = P0 @ M.T
    ref, rest_desc, rest_measures = _pick_rest(motion, sm, P, P0, rest_frame)
    if ref is None:
        Pr, Wr = P0, np.broadcast_to(M, (sk.num_joints, 3, 3))
    else:
        Pr, Wr = P[ref], W[ref]

    xs = standard_tpose(ch)
    fkT = forward(ch, xs)
    pT, WT = fkT.positions, fkT.rotations
    J = ch.joint_index
    role = sm.joint

    # G: the character's T-pose turned onto the source's rest as a whole: the directions
    # from the hips to the hip joints, shoulders and head (directions, not positions: a
    # figure with other proportions has the same directions)
    pairs = [("lfemur", "left_thigh"), ("rfemur", "right_thigh"), ("lhumerus", "left_upperarm"),
             ("rhumerus", "right_upperarm"), ("head", "head")]  # fmt: skip
    a = _unit(np.array([Pr[role(r)] - Pr[role("hips")] for _c, r in pairs]))
    b = _unit(np.array([pT[J(c)] - pT[0] for c, _r in pairs]))
    G = Rotation.align_vectors(a, b)[0].as_matrix()

    drivers: dict[str, tuple] = {"root": ("share", role("hips"), 1, 1)}
    dirs: dict[str, np.ndarray | None] = {"root": None}
    # limbs: the source bone, and where it points at the rest
    for cname, (r_self, r_to) in CHAR_LIMBS.items():
        s = role(r_self)
        to = role(r_to)
        rot_src = s
        if cname[1:] in ("humerus", "femur") and to is not None:
            path = _path_to(sk.parents, int(sk.parents[to]), s)
            if path is not None:  # twist segments in the chain: the one next to the hinge
                rot_src = int(sk.parents[to])
        drivers[cname] = ("share", rot_src, 1, 1)
        if straight_limbs and cname[1:] in ("radius", "tibia"):
            # the rest's elbow and knee count as straight: the forearm and shin point
            # where the upper arm and thigh do
            upper = role(
                CHAR_LIMBS[cname[0] + ("humerus" if cname[1:] == "radius" else "femur")][0]
            )
            dirs[cname] = Pr[s] - Pr[upper]
        elif to is not None:
            dirs[cname] = Pr[to] - Pr[s]
        else:
            ends = _end_point(sk, Pr, Wr, s)
            dirs[cname] = ends[0] - Pr[s] if len(ends) == 1 else None
    # spine and neck: spread by arc length
    hips, head = role("hips"), role("head")
    path = _path_to(sk.parents, head, hips)
    if path is None:
        raise MocapFormatError(
            f"the head ({sk.names[head]}) is not below the hips ({sk.names[hips]}) in the "
            "hierarchy: name the right joints in a joint mapping file (--map)",
            motion.source,
        )
    spine = [j for j in path if j in set(sm.roles.get("spine", []))]
    neck = [j for j in path if j in set(sm.roles.get("neck", []))]
    torso_nodes = [hips, *spine, neck[0] if neck else head]
    neck_nodes = [*neck, head]
    c_torso = np.array([pT[J(n)] for n in (*CHAR_TORSO, CHAR_NECK[0])])
    c_neck = np.array([pT[J(n)] for n in (*CHAR_NECK, "head")])
    for cnames, nodes, cpos in (
        (CHAR_TORSO, torso_nodes, c_torso),
        (CHAR_NECK, neck_nodes, c_neck),
    ):
        src_pos = Pr[nodes]
        if len(nodes) >= 2:
            plan = _chain_plan(nodes, src_pos, cpos)
        else:  # no source neck: the character's neck turns evenly towards the head
            plan = [("share", head, q, len(cnames) + 1) for q in range(1, len(cnames) + 1)]
        tc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cpos, axis=0), axis=1))])
        tc = tc / tc[-1]
        for i, (cname, drv) in enumerate(zip(cnames, plan, strict=True)):
            drivers[cname] = drv
            if len(nodes) < 2:
                dirs[cname] = None
                continue
            # character bones sharing one source bone are swung together (their chord
            # onto the source bone), so the character keeps its own curve inside it
            i0, i1 = i, i + 1
            if drv[0] == "share":
                i0, i1 = i - (drv[2] - 1), i - drv[2] + 1 + drv[3]
            d_src = _polyline_point(src_pos, tc[i1]) - _polyline_point(src_pos, tc[i0])
            dirs[cname] = (d_src, cpos[i1] - cpos[i0])
    drivers["head"] = ("share", head, 1, 1)
    ends = _end_point(sk, Pr, Wr, head)
    neck_dir = Pr[head] - Pr[torso_nodes[-1] if not neck else neck_nodes[-2]]
    best = max(
        ends, key=lambda e: float(np.dot(_unit(e - Pr[head]), _unit(neck_dir))), default=None
    )
    dirs["head"] = (
        best - Pr[head]
        if best is not None and float(np.dot(_unit(best - Pr[head]), _unit(neck_dir))) > 0.7
        else None
    )

    # calibrated world rotations at the rest, and the motion
    Wc = np.broadcast_to(np.eye(3), (F, ch.n_joints, 3, 3)).copy()
    delta: dict[int, np.ndarray] = {}  # world rotation change since the rest, per joint
    group_start: dict[int, np.ndarray] = {}  # the change before a share group began
    for j, jt in enumerate(ch.joints):
        if jt.name not in drivers:
            if jt.parent >= 0:  # rigid or not driven: keep the T-pose relation to the parent
                Wc[:, j] = Wc[:, jt.parent] @ (WT[jt.parent].T @ WT[j])
            continue
        drv = drivers[jt.name]
        if drv[0] == "blend":  # across source bones: their turns, weighted by overlap
            (s0, w0), *rest = drv[1]
            Dj, acc = W[:, s0] @ Wr[s0].T, w0
            for s1, w1 in rest:
                acc += w1
                Dj = slerp_world(Dj, W[:, s1] @ Wr[s1].T, w1 / acc)
        else:
            _, s, q, r = drv
            Ds = W[:, s] @ Wr[s].T
            if q < r:  # one of several character bones on one source bone: a share of its turn
                start = delta[jt.parent] if q == 1 else group_start[jt.parent]
                group_start[j] = start
                Dj = slerp_world(start, Ds, q / r)
            else:
                Dj = Ds
        delta[j] = Dj
        base = G @ WT[j]
        d = dirs.get(jt.name)
        if d is not None:  # swing onto the source bone's rest direction
            d_src, d_char = d if isinstance(d, tuple) else (d, WT[j] @ jt.bone)
            if np.linalg.norm(d_src) > 1e-9 and np.linalg.norm(d_char) > 1e-9:
                base = _swing(G @ d_char, d_src) @ base
        Wc[:, j] = Dj @ base
    X = project_world_rotations(ch, Wc)

    # root path: the source's hip joints, scaled by leg length
    legs_src, legs_char = [], []
    for side, c in (("left", "l"), ("right", "r")):
        t, k, f = role(f"{side}_thigh"), role(f"{side}_shin"), role(f"{side}_foot")
        legs_src.append(np.linalg.norm(Pr[k] - Pr[t]) + np.linalg.norm(Pr[f] - Pr[k]))
        tc_, kc, fc = pT[J(f"{c}femur")], pT[J(f"{c}tibia")], pT[J(f"{c}foot")]
        legs_char.append(np.linalg.norm(kc - tc_) + np.linalg.norm(fc - kc))
    leg_src, leg_char = float(np.mean(legs_src)), float(np.mean(legs_char))
    if not leg_src > 1e-9:
        raise MocapFormatError(
            "zero-length legs at the rest: cannot scale the root path", motion.source
        )
    scale = leg_char / leg_src
    mid_src = 0.5 * (P[:, role("left_thigh")] + P[:, role("right_thigh")]) * scale
    mid_T = 0.5 * (pT[J("lfemur")] + pT[J("rfemur")])
    root_from_mid = WT[0].T @ (pT[0] - mid_T)
    X[:, :3] = mid_src + np.einsum("fij,j->fi", Wc[:, 0], root_from_mid)
    if not np.all(np.isfinite(X)):
        raise MocapFormatError("the retargeted poses are not finite", motion.source)
    if info is not None:
        info.update(sm.report())
        info.update(
            rest=rest_desc,
            rest_frame=ref,
            rest_measures_deg=rest_measures,
            up=up,
            leg_length_file_units=round(leg_src, 4),
            unit=_unit_guess(leg_src, leg_char),
            metres_per_file_unit=round(scale, 6),
        )
    return X


def zero_pose_geometry(motion, sm, up: str = "y") -> dict:
    """The skeleton's zero pose (its OFFSETs, what a tool shows before any frame), in
    the terms retargeting tools care about: legs from vertical, arms from level
    (degrees, positive below), the root's and the hips' height and the lowest point
    (joints and End Sites) above the floor y = 0, in the file's units, Y up (``up``)."""
    sk = motion.skeleton
    P0 = _zero_pose(sk) @ _TO_Y_UP[up].T
    ends = [P0[j] + _TO_Y_UP[up] @ e for j, e in enumerate(sk.end_sites) if e is not None]
    pts = np.concatenate([P0, np.array(ends).reshape(-1, 3)])
    out: dict = {"legs_from_vertical_deg": [], "arms_below_level_deg": []}
    for side in ("left", "right"):
        t, f = sm.joint(f"{side}_thigh"), sm.joint(f"{side}_foot")
        out["legs_from_vertical_deg"].append(
            round(float(_angle(P0[f] - P0[t], np.array([0.0, -1.0, 0.0]))), 2)
        )
        ua = sm.joint(f"{side}_upperarm")
        tip = sm.joint(f"{side}_hand") or sm.joint(f"{side}_forearm")
        arm = P0[tip] - P0[ua]
        out["arms_below_level_deg"].append(
            round(float(np.degrees(np.arcsin(np.clip(-arm[1] / np.linalg.norm(arm), -1, 1)))), 2)
        )
    out["root_height"] = round(float(P0[0, 1]), 4)
    out["hips_height"] = round(float(P0[sm.joint("hips"), 1]), 4)
    out["lowest_point"] = round(float(pts[:, 1].min()), 4)
    return out
