"""Forward kinematics and analytic Jacobians of body points for the character.

Pose vector ``x = (t, r, q)``: root translation t (3, metres), root orientation r
(3, rotation vector), joint coordinates q (D). World rotations compose down the
tree, ``W_j = W_parent A_j``, and joint positions ``p_j = p_parent + W_parent
offset_j`` (see :mod:`core.body.skeleton`). Every coordinate moves the body by a
rotation about a world axis ``w_c`` through its joint ``p_c``, so the Jacobian of
a point P carried by a descendant bone is ``w_c x (P - p_c)``. The axes:

* root r and ball joints (``A = exp(u) Z``, rotation vector u = C v in the bone's
  axis frame C, Z the joint's fixed zero rotation): ``w = W_parent J_l(u) C e_i``
  with J_l the SO(3) left Jacobian (Z, on the right, does not change it);
* hinges (axis a = C e_x): ``w = W_parent a``;
* saddles ``A = R(a2, th2) R(a1, th1)`` (first value applied first, CMU order):
  ``w1 = W_parent R(a2, th2) a1``, ``w2 = W_parent a2``.

All per-joint work is batched by tree depth so that one pose costs a few dozen
numpy calls; :func:`forward_batch` vectorises over poses for databases.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.body.skeleton import BodyPoint, Character
from core.geometry.rotations import left_jacobian, rotvec_to_matrix
from core.util.aot import Kernels


def _jit_kernels():
    from core.body import _fk_kernels

    return _fk_kernels


# the model's arrays as the kernels take them: pose, parents, offsets, kind, cstart,
# frames, zeros, ax1, ax2 (all C-contiguous, float64 or int64)
_MODEL_SIG = (
    "f8[::1], i8[::1], f8[:,::1], i8[::1], i8[::1], f8[:,:,::1], f8[:,:,::1], f8[:,::1], f8[:,::1]"
)
#: The single-pose kernels (core.body._fk_kernels), ahead of time where they can be
#: (core.util.aot: a one-photo process then never imports numba); fk_batch is numba's.
_kern = Kernels(
    Path(__file__).with_name("_fk_kernels.py"),
    _jit_kernels,
    {
        "fk_single": f"void({_MODEL_SIG}, f8[:,:,::1], f8[:,::1])",
        "points_jacobian": f"void({_MODEL_SIG}, i8[::1], f8[:,::1], f8[:,::1], f8[:,::1], f8[:,:,::1])",
    },
)


@dataclass
class _Model:
    n_joints: int
    n_pose: int
    parents: np.ndarray
    offsets: np.ndarray  # (J,3)
    levels: list[tuple[np.ndarray, np.ndarray]]  # (joints, their parents) per depth >= 1
    # vectors fed to one batched Rodrigues call: root r, balls, single-axis coords
    ball_joints: np.ndarray  # (nb,)
    ball_coords: np.ndarray  # (nb,3) indices into x
    ball_frames: np.ndarray  # (nb,3,3)
    axis_joints: np.ndarray  # (na,) joint of each single-axis coordinate
    axis_coords: np.ndarray  # (na,) index into x
    axis_dirs: np.ndarray  # (na,3) world-aligned rest axis
    hinge_rows: np.ndarray  # rows of the single-axis block that are hinges
    hinge_joints: np.ndarray
    saddle_first: np.ndarray  # rows of first-applied axis of each saddle
    saddle_second: np.ndarray
    saddle_joints: np.ndarray
    ancestors: np.ndarray  # (J,J) bool: ancestors[a, j] = a is j or an ancestor of j
    rot_coord_joint: np.ndarray  # (3+D,) joint of each rotational coordinate (x[3:])
    rigid_mask: np.ndarray  # (J,) joint has no coordinates (A = I)
    # flat per-joint arrays for the compiled kernels (core.body._fk_kernels)
    k_kind: np.ndarray  # (J,) 0 root, 1 rigid, 2 ball, 3 hinge, 4 saddle
    k_cstart: np.ndarray  # (J,) index into x of the joint's first coordinate, -1 none
    k_frames: np.ndarray  # (J,3,3)
    k_zeros: np.ndarray  # (J,3,3) zero rotation Z of each ball joint (identity otherwise)
    ball_zeros: np.ndarray  # (nb,3,3)
    k_ax1: np.ndarray  # (J,3) hinge axis / first-applied saddle axis
    k_ax2: np.ndarray  # (J,3) second saddle axis


_KIND_CODE = {"free": 0, "rigid": 1, "ball": 2, "hinge": 3, "saddle": 4}


def _axis(jt, k: int) -> np.ndarray:
    if jt.kind in ("hinge", "saddle") and k < len(jt.axes):
        return jt.frame[:, "xyz".index(jt.axes[k])]
    return np.zeros(3)


#: each character's kinematic model, built once and dropped with the character
_MODELS: dict[int, _Model] = {}


def _model(ch: Character) -> _Model:
    m = _MODELS.get(id(ch))
    if m is not None:
        return m
    J = ch.n_joints
    parents = ch.parents
    depth = np.zeros(J, dtype=int)
    for j in range(1, J):
        depth[j] = depth[parents[j]] + 1
    levels = []
    for d in range(1, depth.max() + 1):
        idx = np.flatnonzero(depth == d)
        levels.append((idx, parents[idx]))
    ball_j, ball_c, ball_f = [], [], []
    ax_j, ax_c, ax_d = [], [], []
    hinge_rows, hinge_j, s1, s2, sj = [], [], [], [], []
    for j, jt in enumerate(ch.joints):
        s = int(ch.coord_start[j]) + 6
        if jt.kind == "ball":
            ball_j.append(j)
            ball_c.append([s, s + 1, s + 2])
            ball_f.append(jt.frame)
        elif jt.kind == "hinge":
            hinge_rows.append(len(ax_j))
            hinge_j.append(j)
            ax_j.append(j)
            ax_c.append(s)
            ax_d.append(jt.frame[:, "xyz".index(jt.axes)])
        elif jt.kind == "saddle":
            s1.append(len(ax_j))
            s2.append(len(ax_j) + 1)
            sj.append(j)
            for k, a in enumerate(jt.axes):
                ax_j.append(j)
                ax_c.append(s + k)
                ax_d.append(jt.frame[:, "xyz".index(a)])
    anc = np.zeros((J, J), dtype=bool)
    for j in range(J):
        a = j
        while a >= 0:
            anc[a, j] = True
            a = parents[a]
    rot_joint = np.zeros(3 + ch.n_coords, dtype=int)
    rot_joint[3:] = ch.coord_joint
    m = _Model(
        n_joints=J,
        n_pose=ch.n_pose,
        parents=parents,
        offsets=np.array([jt.offset for jt in ch.joints]),
        levels=levels,
        ball_joints=np.array(ball_j, dtype=int),
        ball_coords=np.array(ball_c, dtype=int).reshape(-1, 3),
        ball_frames=np.array(ball_f).reshape(-1, 3, 3),
        axis_joints=np.array(ax_j, dtype=int),
        axis_coords=np.array(ax_c, dtype=int),
        axis_dirs=np.array(ax_d).reshape(-1, 3),
        hinge_rows=np.array(hinge_rows, dtype=int),
        hinge_joints=np.array(hinge_j, dtype=int),
        saddle_first=np.array(s1, dtype=int),
        saddle_second=np.array(s2, dtype=int),
        saddle_joints=np.array(sj, dtype=int),
        ancestors=anc,
        rot_coord_joint=rot_joint,
        rigid_mask=np.array([jt.kind == "rigid" for jt in ch.joints]),
        k_kind=np.array([_KIND_CODE[jt.kind] for jt in ch.joints], dtype=np.int64),
        k_cstart=np.where(ch.coord_start >= 0, ch.coord_start + 6, -1).astype(np.int64),
        k_frames=np.array([jt.frame for jt in ch.joints], dtype=float),
        k_zeros=np.array([jt.zero for jt in ch.joints], dtype=float),
        ball_zeros=np.array([ch.joints[j].zero for j in ball_j], dtype=float).reshape(-1, 3, 3),
        k_ax1=np.array([_axis(jt, 0) for jt in ch.joints], dtype=float),
        k_ax2=np.array([_axis(jt, 1) for jt in ch.joints], dtype=float),
    )
    _MODELS[id(ch)] = m
    weakref.finalize(ch, _MODELS.pop, id(ch), None)
    return m


@dataclass
class FKResult:
    """World positions (J,3) and rotations (J,3,3) of every joint, plus local rotations
    and what the Jacobian needs (kept so a Jacobian after FK costs no second FK)."""

    positions: np.ndarray
    rotations: np.ndarray
    local: np.ndarray
    ball_u: np.ndarray  # (nb,3) rotation vectors u = C v of the ball joints
    axis_R: np.ndarray  # (na,3,3) rotations of the single-axis coordinates
    root_r: np.ndarray


def _check_pose(m: _Model, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape[-1] != m.n_pose:
        raise ValueError(f"pose vector must have {m.n_pose} entries (6 + D), got {x.shape[-1]}")
    return x


def forward(ch: Character, x: np.ndarray) -> FKResult:
    """FK of one pose."""
    m = _model(ch)
    x = _check_pose(m, x)
    nb = len(m.ball_joints)
    u = np.einsum("bij,bj->bi", m.ball_frames, x[m.ball_coords]) if nb else np.zeros((0, 3))
    vecs = np.concatenate([x[3:6][None], u, m.axis_dirs * x[m.axis_coords][:, None]])
    R = rotvec_to_matrix(vecs)
    A = np.empty((m.n_joints, 3, 3))
    A[:] = np.eye(3)
    A[0] = R[0]
    A[m.ball_joints] = R[1 : 1 + nb] @ m.ball_zeros
    axis_R = R[1 + nb :]
    A[m.hinge_joints] = axis_R[m.hinge_rows]
    A[m.saddle_joints] = axis_R[m.saddle_second] @ axis_R[m.saddle_first]
    W = np.empty_like(A)
    P = np.empty((m.n_joints, 3))
    W[0] = A[0]
    P[0] = x[:3]
    for idx, par in m.levels:
        Wp = W[par]
        W[idx] = Wp @ A[idx]
        P[idx] = P[par] + np.einsum("nij,nj->ni", Wp, m.offsets[idx])
    return FKResult(P, W, A, u, axis_R, x[3:6].copy())


def joint_positions(ch: Character, x: np.ndarray) -> np.ndarray:
    """World positions (J,3) of every joint for one pose (compiled)."""
    return world_transforms(ch, x)[0]


def world_transforms(ch: Character, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (J,3) and rotations (J,3,3) of one pose (compiled)."""
    m = _model(ch)
    x = np.ascontiguousarray(_check_pose(m, x))
    P = np.empty((m.n_joints, 3))
    W = np.empty((m.n_joints, 3, 3))
    _kern.fk_single(
        x, m.parents, m.offsets, m.k_kind, m.k_cstart, m.k_frames, m.k_zeros, m.k_ax1, m.k_ax2, W, P
    )
    return P, W


@dataclass
class PointSet:
    """Body points compiled for fast repeated evaluation (joint indices, offsets, masks)."""

    joints: np.ndarray  # (M,)
    offsets: np.ndarray  # (M,3)
    mask: np.ndarray  # (M, 3+D) float: coordinate c moves point m

    def __len__(self) -> int:
        return len(self.joints)


def compile_points(ch: Character, points: Sequence[BodyPoint | str | tuple]) -> PointSet:
    m = _model(ch)
    bps = [ch.body_point(p) for p in points]
    joints = np.array([b.joint for b in bps], dtype=int)
    offsets = np.array([b.offset for b in bps], dtype=float).reshape(-1, 3)
    mask = np.ascontiguousarray(m.ancestors[m.rot_coord_joint][:, joints].T, dtype=float)
    return PointSet(joints, offsets, mask)


def point_positions(ch: Character, x: np.ndarray, points: PointSet, fk: FKResult | None = None):
    """World positions (M,3) of compiled body points (compiled FK unless ``fk`` given)."""
    if fk is None:
        P, W = world_transforms(ch, x)
    else:
        P, W = fk.positions, fk.rotations
    return P[points.joints] + np.einsum("mij,mj->mi", W[points.joints], points.offsets)


def rotation_axes(ch: Character, fk: FKResult) -> tuple[np.ndarray, np.ndarray]:
    """World axis and pivot of every rotational coordinate (x[3:]): (3+D,3) each."""
    m = _model(ch)
    D = ch.n_coords
    axes = np.empty((3 + D, 3))
    W = fk.rotations
    axes[0:3] = left_jacobian(fk.root_r).T  # rows = columns of J_l
    nb = len(m.ball_joints)
    if nb:
        Wp = W[m.parents[m.ball_joints]]
        cols = Wp @ left_jacobian(fk.ball_u) @ m.ball_frames  # (nb,3,3), columns = axes
        axes[m.ball_coords.reshape(-1) - 3] = cols.transpose(0, 2, 1).reshape(-1, 3)
    if len(m.axis_joints):
        Wp = W[m.parents[m.axis_joints]]
        dirs = m.axis_dirs.copy()
        if len(m.saddle_first):
            # first-applied saddle axis is seen through the second rotation
            dirs[m.saddle_first] = np.einsum(
                "nij,nj->ni", fk.axis_R[m.saddle_second], m.axis_dirs[m.saddle_first]
            )
        axes[m.axis_coords - 3] = np.einsum("nij,nj->ni", Wp, dirs)
    pivots = fk.positions[m.rot_coord_joint]
    return axes, pivots


def point_jacobian(ch: Character, x: np.ndarray, points: PointSet) -> tuple[np.ndarray, np.ndarray]:
    """Positions (M,3) and Jacobians (M,3,6+D) of body points w.r.t. the full pose x.

    The solver's hot path: one compiled call (``core.body._fk_kernels``)."""
    m = _model(ch)
    x = np.ascontiguousarray(_check_pose(m, x))
    P = np.empty((len(points), 3))
    Jac = np.empty((len(points), 3, m.n_pose))
    _kern.points_jacobian(
        x,
        m.parents,
        m.offsets,
        m.k_kind,
        m.k_cstart,
        m.k_frames,
        m.k_zeros,
        m.k_ax1,
        m.k_ax2,
        points.joints,
        points.offsets,
        points.mask,
        P,
        Jac,
    )
    return P, Jac


def scale_map(ch: Character, points: PointSet, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`point_scale_jacobian` needs for ``points`` and a block of scale
    variables z with ``d log(multiplier of bone b) / d z_g = A[b, g]``: ``S`` (M, J, G),
    ``S[m, c, g] = A[parent(c), g]`` for every joint c on point m's chain (its joint
    and its ancestors, the root excluded), and ``O`` (M, G) = ``A[joint(m)]``."""
    m = _model(ch)
    A = np.asarray(A, dtype=float)
    chain = m.ancestors[:, points.joints].T.copy()  # (M, J): c is j_m or an ancestor
    chain[:, 0] = False
    par = np.maximum(m.parents, 0)
    S = chain[:, :, None] * A[par][None, :, :]
    return np.ascontiguousarray(S), A[points.joints].copy()


def point_scale_jacobian(
    ch: Character,
    x: np.ndarray,
    points: PointSet,
    bone_scale: np.ndarray,
    smap: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (M,3), pose Jacobians (M,3,6+D) and scale Jacobians (M,3,G) of body
    points on ``ch`` with every bone b scaled by ``bone_scale[b]`` (its rest vector,
    its children's offsets and the body points on it), G scale variables as in
    :func:`scale_map`.

    A bone's multiplier moves everything beyond its end along the bone's current
    world vector, so ``dP / d log m_b`` is ``p_child - p_b`` for a bone on the
    point's chain and ``P - p_joint`` for the point's own bone (no extra FK terms:
    rotations do not depend on lengths)."""
    mdl = _model(ch)
    x = np.ascontiguousarray(_check_pose(mdl, x))
    bs = np.asarray(bone_scale, dtype=float)
    par = np.maximum(mdl.parents, 0)
    offsets = np.ascontiguousarray(mdl.offsets * bs[par][:, None])
    poff = np.ascontiguousarray(points.offsets * bs[points.joints][:, None])
    P = np.empty((len(points), 3))
    Jac = np.empty((len(points), 3, mdl.n_pose))
    args = (mdl.k_kind, mdl.k_cstart, mdl.k_frames, mdl.k_zeros, mdl.k_ax1, mdl.k_ax2)
    _kern.points_jacobian(x, mdl.parents, offsets, *args, points.joints, poff, points.mask, P, Jac)
    Pj = np.empty((mdl.n_joints, 3))
    W = np.empty((mdl.n_joints, 3, 3))
    _kern.fk_single(x, mdl.parents, offsets, *args, W, Pj)
    E = Pj - Pj[par]  # (J,3) world vector of the bone ending at each joint
    S, O = smap
    Jz = np.einsum("mcg,ca->mag", S, E) + O[:, None, :] * (P - Pj[points.joints])[:, :, None]
    return P, Jac, Jz


def point_jacobian_reference(
    ch: Character, x: np.ndarray, points: PointSet, fk: FKResult | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """numpy implementation of :func:`point_jacobian` (the reference in the tests)."""
    fk = forward(ch, x) if fk is None else fk
    P = point_positions(ch, x, points, fk)
    axes, pivots = rotation_axes(ch, fk)
    d = P[:, None, :] - pivots[None, :, :]  # (M, 3+D, 3)
    w = axes[None]
    cx = w[..., 1] * d[..., 2] - w[..., 2] * d[..., 1]
    cy = w[..., 2] * d[..., 0] - w[..., 0] * d[..., 2]
    cz = w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]
    M = len(points)
    Jac = np.zeros((M, 3, ch.n_pose))
    Jac[:, 0, 0] = Jac[:, 1, 1] = Jac[:, 2, 2] = 1.0
    Jac[:, 0, 3:] = cx * points.mask
    Jac[:, 1, 3:] = cy * points.mask
    Jac[:, 2, 3:] = cz * points.mask
    return P, Jac


def _rodrigues_soa(v: np.ndarray) -> np.ndarray:
    """Rodrigues on a (3, ...) stack -> (3, 3, ...), contiguous per component.

    Uses b = 2 sin^2(t/2)/t^2, free of the cancellation in (1 - cos t)/t^2, so no
    small-angle branch is needed.
    """
    x, y, z = v[0], v[1], v[2]
    theta = np.sqrt(x * x + y * y + z * z)
    np.maximum(theta, 1e-12, out=theta)
    h = 0.5 * theta
    sh = np.sin(h)
    a = 2.0 * sh * np.cos(h) / theta
    b = 2.0 * sh * sh / (theta * theta)
    c = 1.0 - 2.0 * sh * sh
    out = np.empty((3, 3) + x.shape)
    bx, by, bz = b * x, b * y, b * z
    ax, ay, az = a * x, a * y, a * z
    out[0, 0] = c + bx * x
    out[1, 1] = c + by * y
    out[2, 2] = c + bz * z
    bxy, bxz, byz = bx * y, bx * z, by * z
    out[0, 1] = bxy - az
    out[1, 0] = bxy + az
    out[0, 2] = bxz + ay
    out[2, 0] = bxz - ay
    out[1, 2] = byz - ax
    out[2, 1] = byz + ax
    return out


def _matmul_soa(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3,3,...) @ (3,3,...) element by element (contiguous, no tiny-matrix loops)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
    return out


def _local_soa(m: _Model, xt: np.ndarray) -> np.ndarray:
    """Local rotations (3,3,J,n) from transposed poses xt (n_pose, n)."""
    n = xt.shape[1]
    nb = len(m.ball_joints)
    u = np.einsum("bij,bjn->ibn", m.ball_frames, xt[m.ball_coords])  # (3,nb,n)
    ax = m.axis_dirs.T[:, :, None] * xt[m.axis_coords][None]  # (3,na,n)
    V = np.concatenate([xt[3:6][:, None, :], u, ax], axis=1)
    R = _rodrigues_soa(V)  # (3,3,1+nb+na,n)
    A = np.zeros((3, 3, m.n_joints, n))
    A[0, 0] = A[1, 1] = A[2, 2] = 1.0
    A[:, :, 0] = R[:, :, 0]
    A[:, :, m.ball_joints] = _matmul_soa(
        R[:, :, 1 : 1 + nb], m.ball_zeros.transpose(1, 2, 0)[:, :, :, None]
    )
    axis_R = R[:, :, 1 + nb :]
    A[:, :, m.hinge_joints] = axis_R[:, :, m.hinge_rows]
    A[:, :, m.saddle_joints] = _matmul_soa(
        axis_R[:, :, m.saddle_second], axis_R[:, :, m.saddle_first]
    )
    return A


def forward_batch(ch: Character, X: np.ndarray) -> np.ndarray:
    """Joint positions (N,J,3) of N poses (compiled, parallel over poses)."""
    m = _model(ch)
    X = np.ascontiguousarray(_check_pose(m, np.atleast_2d(X)))
    P = np.empty((X.shape[0], m.n_joints, 3))
    _kern.fk_batch(
        X, m.parents, m.offsets, m.k_kind, m.k_cstart, m.k_frames, m.k_zeros, m.k_ax1, m.k_ax2, P
    )
    return P


def forward_batch_with_rotations(ch: Character, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (N,J,3) and world rotations (N,J,3,3) of N poses (numpy)."""
    m = _model(ch)
    X = _check_pose(m, np.atleast_2d(X))
    A = local_rotations_batch(ch, X)
    W = np.empty_like(A)
    P = np.empty((len(X), m.n_joints, 3))
    W[:, 0] = A[:, 0]
    P[:, 0] = X[:, :3]
    for idx, par in m.levels:
        Wp = W[:, par]
        W[:, idx] = Wp @ A[:, idx]
        P[:, idx] = P[:, par] + np.einsum("nkij,kj->nki", Wp, m.offsets[idx])
    return P, W


def local_rotations(ch: Character, x: np.ndarray) -> np.ndarray:
    """Local rotations A_j (J,3,3) of one pose (what BVH export writes per joint)."""
    return forward(ch, x).local


def local_rotations_batch(ch: Character, X: np.ndarray) -> np.ndarray:
    """Local rotations (N,J,3,3) of N poses."""
    m = _model(ch)
    X = _check_pose(m, np.atleast_2d(X))
    return _local_soa(m, np.ascontiguousarray(X.T)).transpose(3, 2, 0, 1).copy()
