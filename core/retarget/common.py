"""What every retargeting path shares: local and world rotations projected onto the
character's joint coordinates, the character's T-poses, and small rotation helpers."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character
from core.geometry.rotations import axis_rotation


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


def project_world_rotations(ch: Character, Wc: np.ndarray, hinges: str = "rotation") -> np.ndarray:
    """Poses (F, 6+D), translation zero, closest to world rotations Wc (F, J, 3, 3).

    Each joint's local rotation is taken against its parent as *projected* (what
    the parent's coordinates can make), so projection errors do not pile up along
    a chain; rigid joints follow their parent. ``hinges="direction"``: a hinge
    (elbow, knee) takes the angle that points its bone closest to where Wc points it,
    whatever Wc's twist about the bone (:func:`hinge_angle_towards`): the twist of a
    foreign forearm or shin says nothing the character's hinge can hold."""
    if hinges not in ("rotation", "direction"):
        raise ValueError(f"hinges must be 'rotation' or 'direction', not {hinges!r}")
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
            if hinges == "direction" and jt.kind == "hinge":
                qj = hinge_angle_towards(ch, j, A @ jt.bone, qj[:, 0])[:, None]
            X[:, 6 + sl.start : 6 + sl.stop] = qj
            Wact[:, j] = Wact[:, jt.parent] @ joint_rotation(ch, j, qj)
        else:
            Wact[:, j] = Wact[:, jt.parent]
    X[:, 3:6] = Rotation.from_matrix(Wc[:, 0]).as_rotvec()
    return X


def hinge_angle_towards(ch: Character, j: int, d: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Angles (F,) of hinge joint j that turn its bone closest to directions d (F, 3) in
    its parent's frame: the bone's and d's parts across the axis, the angle between them
    (``fallback`` where d lies along the axis)."""
    jt = ch.joints[j]
    a = jt.frame[:, "xyz".index(jt.axes)]
    b = jt.bone - np.dot(jt.bone, a) * a
    dp = d - np.outer(d @ a, a)
    ok = (np.linalg.norm(dp, axis=1) > 1e-9 * np.maximum(np.linalg.norm(d, axis=1), 1e-300)) & (
        np.linalg.norm(b) > 1e-12
    )
    th = np.arctan2(np.cross(b, dp) @ a, dp @ b)
    return np.where(ok, th, fallback)


def joint_rotation(ch: Character, j: int, qj: np.ndarray) -> np.ndarray:
    """Local rotation (F,3,3) of joint j from its coordinates (F, n_coords)."""
    from core.body.kinematics import local_rotations_batch

    X = np.zeros((qj.shape[0], ch.n_pose))
    sl = ch.coords_of(ch.joints[j].name)
    X[:, 6 + sl.start : 6 + sl.stop] = qj
    return local_rotations_batch(ch, X)[:, j]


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


def tpose(ch: Character) -> np.ndarray:
    """The character in CMU's conversion T-pose (legs vertical, arms level), x (6+D,)."""
    A = np.broadcast_to(np.eye(3), (1, ch.n_joints, 3, 3)).copy()
    for name, axis, deg in CMU_TPOSE:
        A[0, ch.joint_index(name)] = axis_rotation("xyz".index(axis), np.deg2rad(deg))
    x = ch.rest_pose()
    x[6:] = project_local_rotations(ch, A)[0]
    return x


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
        A[0, j] = swing(leg, np.array([0.0, -1.0, 0.0]))
    x[6:] = project_local_rotations(ch, A)[0]
    fk = forward(ch, x)
    ends = fk.positions + np.einsum(
        "jab,jb->ja", fk.rotations, np.array([jt.bone for jt in ch.joints])
    )
    x[1] = -min(float(fk.positions[:, 1].min()), float(ends[:, 1].min()))
    return x


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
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


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) between direction arrays a and b (..., 3)."""
    c = np.clip(np.sum(unit(a) * unit(b), axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(c))
