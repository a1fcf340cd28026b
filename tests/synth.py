"""Synthesise CMU-like ASF/AMC and Daz-like BVH text from the character.

Raw CMU files must never be committed, so the readers are tested on files made
here: an ASF whose bones are the character's (directions, lengths in ASF units,
``axis`` frames, CMU's DOF lists) and AMC frames that are the exact inverse of
:func:`core.retarget.retarget.amc_to_poses`, so reading them back must give the
same joint positions. :func:`daz_bvh` makes a Daz/Poser-like BVH (Daz joint
names and hierarchy, a reference frame prepended) from character poses, on a
figure whose rest offsets and rest frames differ from the character's.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.kinematics import forward, forward_batch_with_rotations
from core.body.skeleton import Character
from core.mocap.asf import INCH

#: DOFs CMU gives bones the character keeps rigid (toes, wrist twist, hands, fingers, thumbs).
RIGID_DOFS: dict[str, tuple[str, ...]] = {
    "ltoes": ("rx",),
    "rtoes": ("rx",),
    "lwrist": ("ry",),
    "rwrist": ("ry",),
    "lhand": ("rx", "rz"),
    "rhand": ("rx", "rz"),
    "lfingers": ("rx",),
    "rfingers": ("rx",),
    "lthumb": ("rx", "rz"),
    "rthumb": ("rx", "rz"),
    "lclavicle": ("ry", "rz"),
    "rclavicle": ("ry", "rz"),
}

#: Bone order of the frames in CMU's AMC files.
CMU_AMC_ORDER: tuple[str, ...] = (
    "root lowerback upperback thorax lowerneck upperneck head rclavicle rhumerus rradius "
    "rwrist rhand rfingers rthumb lclavicle lhumerus lradius lwrist lhand lfingers lthumb "
    "rfemur rtibia rfoot rtoes lfemur ltibia lfoot ltoes"
).split()


def asf_dofs(ch: Character) -> dict[str, tuple[str, ...]]:
    """CMU's DOF list of every bone (hip joints: none)."""
    out: dict[str, tuple[str, ...]] = {}
    for jt in ch.joints[1:]:
        if jt.kind == "ball":
            out[jt.name] = ("rx", "ry", "rz")
        elif jt.kind in ("hinge", "saddle"):
            out[jt.name] = tuple("r" + a for a in jt.axes)
        else:
            out[jt.name] = RIGID_DOFS.get(jt.name, ())
    return out


def _num(v: float, digits: int = 17) -> str:
    return f"{float(v) + 0.0:.{digits}g}"


def frame_axis_degrees(frame: np.ndarray) -> np.ndarray:
    """ASF ``axis a b c XYZ`` values of a frame C = Rz(c) Ry(b) Rx(a)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock (wrists): still exact
        return Rotation.from_matrix(frame).as_euler("ZYX", degrees=True)[::-1]


def character_asf(ch: Character, length_unit: float = 0.45, newline: str = "\n") -> str:
    """An ASF of the character's 30 CMU bones, as CMU writes them."""
    mpu = INCH / length_unit
    dofs = asf_dofs(ch)
    out = [
        "# AST/ASF file synthesised by tests/synth.py",
        ":version 1.10",
        ":name posetrace-synth",
        ":units",
        "  mass 1.0",
        f"  length {_num(length_unit)}",
        "  angle deg",
        ":documentation",
        "   made from the character, not from CMU data",
        ":root",
        "   order TX TY TZ RX RY RZ",
        "   axis XYZ",
        "   position 0 0 0",
        "   orientation 0 0 0",
        ":bonedata",
    ]
    for i, jt in enumerate(ch.joints[1:], start=1):
        length = float(np.linalg.norm(jt.bone))
        direction = jt.bone / length
        axis = frame_axis_degrees(jt.frame)
        out += [
            "  begin",
            f"     id {i}",
            f"     name {jt.name}",
            "     direction " + " ".join(_num(v) for v in direction),
            f"     length {_num(length / mpu)}",
            "     axis " + " ".join(_num(v) for v in axis) + "  XYZ",
        ]
        if dofs[jt.name]:
            out.append("    dof " + " ".join(dofs[jt.name]))
            lim = ["(-180.0 180.0)"] * len(dofs[jt.name])
            out.append("    limits " + lim[0])
            out += ["           " + x for x in lim[1:]]
        out.append("  end")
    out += [":hierarchy", "  begin"]
    for j, jt in enumerate(ch.joints):
        kids = ch.children(j)
        if kids:
            out.append("    " + " ".join([jt.name] + [ch.joints[k].name for k in kids]))
    out.append("  end")
    return newline.join(out) + newline


def random_poses(
    ch: Character, rng: np.random.Generator, n: int, spread: float = 1.0
) -> np.ndarray:
    """Poses (n, 6+D): joint coordinates uniform in the limit boxes shrunk by ``spread``
    about their centre, any root orientation, the pelvis about 1 m up."""
    X = np.zeros((n, ch.n_pose))
    X[:, :3] = rng.normal([0.0, 1.0, 0.0], 0.5, (n, 3))
    X[:, 3:6] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_rotvec()
    mid, half = 0.5 * (ch.lower + ch.upper), 0.5 * (ch.upper - ch.lower) * spread
    X[:, 6:] = rng.uniform(mid - half, mid + half, (n, ch.n_coords))
    return X


def amc_values(ch: Character, X: np.ndarray, length_unit: float = 0.45) -> dict[str, np.ndarray]:
    """Bone -> (F, k) AMC values (degrees, ASF units) that :func:`amc_to_poses` maps back to X.

    Ball joints: rotation vector -> Euler (rx, ry, rz) with R = Rz Ry Rx; hinges and
    saddles: their angles directly; the root: translation in ASF units plus its Euler
    angles. Bones the character keeps rigid get zeros (see :func:`character_amc`).
    """
    X = np.atleast_2d(X)
    F = len(X)
    mpu = INCH / length_unit
    dofs = asf_dofs(ch)

    def euler_xyz(rotvec: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return Rotation.from_rotvec(rotvec).as_euler("ZYX", degrees=True)[:, ::-1]

    out = {"root": np.concatenate([X[:, :3] / mpu, euler_xyz(X[:, 3:6])], axis=1)}
    for jt in ch.joints[1:]:
        names = dofs[jt.name]
        if not names:
            continue
        sl = ch.coords_of(jt.name)
        q = X[:, 6 + sl.start : 6 + sl.stop]
        if jt.kind == "ball":
            # character A = exp(C v) Z; ASF A = C R C^T  ->  R = C^T exp(C v) Z C
            A = Rotation.from_rotvec(q @ jt.frame.T).as_matrix() @ jt.zero
            R = jt.frame.T @ A @ jt.frame
            e = euler_xyz(Rotation.from_matrix(R).as_rotvec())
            out[jt.name] = np.stack([e[:, "xyz".index(d[1])] for d in names], axis=1)
        elif jt.kind in ("hinge", "saddle"):
            out[jt.name] = np.degrees(np.stack([q[:, jt.axes.index(d[1])] for d in names], 1))
        else:
            out[jt.name] = np.zeros((F, len(names)))
    return out


def format_amc(
    values: dict[str, np.ndarray],
    order: list[str] | tuple[str, ...] = CMU_AMC_ORDER,
    newline: str = "\n",
    first_frame: int = 1,
    digits: int = 15,
    frame_orders: dict[int, list[str]] | None = None,
    header: bool = True,
) -> str:
    """AMC text; ``frame_orders`` gives some frames (0-based) another bone order."""
    F = len(values["root"])
    out = ["#!OML:ASF synthesised", ":FULLY-SPECIFIED", ":DEGREES"] if header else []
    for f in range(F):
        out.append(str(first_frame + f))
        for name in (frame_orders or {}).get(f, order):
            if name in values:
                out.append(" ".join([name] + [_num(v, digits) for v in values[name][f]]))
    return newline.join(out) + newline


def character_amc(
    ch: Character,
    X: np.ndarray,
    rng: np.random.Generator | None = None,
    newline: str = "\n",
    **kw,
) -> str:
    """AMC text of poses X; with ``rng`` the character's rigid bones get random values
    (amc_to_poses must ignore them, as the character has no coordinates there)."""
    vals = amc_values(ch, X)
    if rng is not None:
        for name in RIGID_DOFS:
            vals[name] = rng.uniform(-40, 40, vals[name].shape)
    return format_amc(vals, newline=newline, **kw)


# --- a Daz/Poser-like BVH ----------------------------------------------------------------

#: Daz joint -> (parent, character joint whose *rotation* it carries or None (rigid),
#: character joint whose T-pose *position* it sits at, or a (joint, fraction) point
#: along that joint's bone).
DAZ_FIGURE: tuple[tuple[str, str | None, str | None, tuple[str, float]], ...] = (
    ("hip", None, "root", ("root", 0.0)),
    ("abdomen", "hip", "upperback", ("upperback", 0.0)),
    ("chest", "abdomen", "thorax", ("thorax", 0.0)),
    ("neck", "chest", "upperneck", ("upperneck", 0.0)),
    ("head", "neck", "head", ("head", 0.0)),
    ("leftEye", "head", None, ("head", 0.6)),
    ("rightEye", "head", None, ("head", 0.7)),
    ("rCollar", "chest", "rclavicle", ("rclavicle", 0.0)),
    ("rShldr", "rCollar", "rhumerus", ("rhumerus", 0.0)),
    ("rForeArm", "rShldr", "rradius", ("rradius", 0.0)),
    ("rHand", "rForeArm", None, ("rhand", 0.0)),
    ("rThumb1", "rHand", None, ("rthumb", 0.3)),
    ("rIndex1", "rHand", None, ("rfingers", 0.0)),
    ("rIndex2", "rIndex1", None, ("rfingers", 0.5)),
    ("lCollar", "chest", "lclavicle", ("lclavicle", 0.0)),
    ("lShldr", "lCollar", "lhumerus", ("lhumerus", 0.0)),
    ("lForeArm", "lShldr", "lradius", ("lradius", 0.0)),
    ("lHand", "lForeArm", None, ("lhand", 0.0)),
    ("lThumb1", "lHand", None, ("lthumb", 0.3)),
    ("lIndex1", "lHand", None, ("lfingers", 0.0)),
    ("lIndex2", "lIndex1", None, ("lfingers", 0.5)),
    ("rButtock", "hip", None, ("rhipjoint", 0.5)),
    ("rThigh", "rButtock", "rfemur", ("rfemur", 0.0)),
    ("rShin", "rThigh", "rtibia", ("rtibia", 0.0)),
    ("rFoot", "rShin", "rfoot", ("rfoot", 0.0)),
    ("lButtock", "hip", None, ("lhipjoint", 0.5)),
    ("lThigh", "lButtock", "lfemur", ("lfemur", 0.0)),
    ("lShin", "lThigh", "ltibia", ("ltibia", 0.0)),
    ("lFoot", "lShin", "lfoot", ("lfoot", 0.0)),
)
_DAZ_LEGS = {"rThigh", "rShin", "rFoot", "lThigh", "lShin", "lFoot"}


def daz_bvh(
    ch: Character,
    X: np.ndarray,
    rng: np.random.Generator,
    unit: float = 93.0,
    upper_scale: float = 1.12,
    hip_shift: tuple[float, float, float] = (0.0, 0.04, -0.02),
    rest_frame_degrees: float = 60.0,
) -> str:
    """A Daz-like BVH of poses X with the T-pose prepended as frame 1.

    The figure differs from the character on purpose: lengths in ``unit`` per metre
    (about centimetres), the upper body ``upper_scale`` times longer, the hip joint
    ``hip_shift`` metres away from the character's root, and every joint's rest
    frame (its zero-channel orientation) turned by a random rotation of up to
    ``rest_frame_degrees`` from the T-pose: the reference frame holds the rotations
    that bring the rest pose into the T-pose, which is all the converter may use.
    Legs keep the character's proportions (the converter scales the root path by
    leg length). Joints carrying a character joint's rotation turn as that joint
    does since the T-pose, W_s(f) = W_char(f) W_char(T)^T W_s(T); the others are
    rigid on their parent.
    """
    from core.retarget.retarget import tpose

    X = np.atleast_2d(X)
    F = len(X)
    xt = tpose(ch)
    fkT = forward(ch, xt)
    pT, WT = fkT.positions, fkT.rotations
    Pc, Wc = forward_batch_with_rotations(ch, X)

    names = [d[0] for d in DAZ_FIGURE]
    parent = [names.index(d[1]) if d[1] else -1 for d in DAZ_FIGURE]

    def tpose_point(spec: tuple[str, float]) -> np.ndarray:
        j = ch.joint_index(spec[0])
        return pT[j] + spec[1] * (WT[j] @ ch.joints[j].bone)

    # reference (T-pose) positions of the Daz figure, in metres before ``unit``
    shift = np.asarray(hip_shift, dtype=float)
    P_ref = np.zeros((len(names), 3))
    for s, (name, _par, _rot, spec) in enumerate(DAZ_FIGURE):
        if parent[s] < 0:
            P_ref[s] = pT[0] + shift
            continue
        p = parent[s]
        if name in _DAZ_LEGS or name.endswith("Buttock"):
            # rigid on the hip (buttocks, thighs) or on the leg: keep the character's geometry
            P_ref[s] = tpose_point(spec)
        else:
            P_ref[s] = P_ref[p] + upper_scale * (tpose_point(spec) - tpose_point(DAZ_FIGURE[p][3]))
    # rest frames G_s: the figure's world orientation in the reference frame
    G = Rotation.random(len(names), random_state=rng.integers(1 << 31)).as_rotvec()
    G *= np.deg2rad(rest_frame_degrees) * rng.uniform(0.3, 1.0, (len(names), 1)) / np.pi
    G = Rotation.from_rotvec(G).as_matrix()
    G[0] = np.eye(3)  # the converters write the root unrotated in the reference frame
    offsets = np.zeros((len(names), 3))
    for s in range(1, len(names)):
        offsets[s] = G[parent[s]].T @ (P_ref[s] - P_ref[parent[s]])
    # world rotations per frame; frame 0 is the reference
    Ws = np.zeros((F + 1, len(names), 3, 3))
    Ws[0] = G
    for s, (_name, _par, rot, _spec) in enumerate(DAZ_FIGURE):
        if rot is not None:
            j = ch.joint_index(rot)
            Ws[1:, s] = Wc[:, j] @ WT[j].T @ G[s]
        else:
            p = parent[s]
            Ws[1:, s] = Ws[1:, p] @ (G[p].T @ G[s])
    L = np.empty_like(Ws)
    L[:, 0] = Ws[:, 0]
    for s in range(1, len(names)):
        L[:, s] = np.einsum("fji,fjk->fik", Ws[:, parent[s]], Ws[:, s])
    # root path: a point rigid on the hip at reference position Q moves to
    # p_root(f) + W_root(f) (Q - pT_root); the hip joint is such a point
    root = np.empty((F + 1, 3))
    root[0] = P_ref[0]
    root[1:] = Pc[:, 0] + np.einsum("fij,j->fi", Wc[:, 0], P_ref[0] - pT[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        root_ang = Rotation.from_matrix(L[:, 0]).as_euler("ZYX", degrees=True)
        other = Rotation.from_matrix(L[:, 1:].reshape(-1, 3, 3)).as_euler("ZXY", degrees=True)
    other = other.reshape(F + 1, len(names) - 1, 3)
    root_ang[0] = 0.0
    cols = [root * unit, root_ang, other.reshape(F + 1, -1)]
    table = np.concatenate(cols, axis=1)

    lines = ["HIERARCHY"]

    def emit(s: int, depth: int) -> None:
        tab = "  " * depth
        kw = "ROOT" if s == 0 else "JOINT"
        lines.append(f"{tab}{kw} {names[s]}")
        lines.append(f"{tab}{{")
        lines.append(f"{tab}  OFFSET " + " ".join(_num(v, 12) for v in offsets[s] * unit))
        if s == 0:
            lines.append(
                f"{tab}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            )
        else:
            lines.append(f"{tab}  CHANNELS 3 Zrotation Xrotation Yrotation")
        kids = [k for k in range(len(names)) if parent[k] == s]
        if not kids:
            lines.extend([f"{tab}  End Site", f"{tab}  {{", f"{tab}    OFFSET 1 0 0", f"{tab}  }}"])
        for k in kids:
            emit(k, depth + 1)
        lines.append(f"{tab}}}")

    emit(0, 0)
    # DAZ_FIGURE is listed depth-first, so the channel columns are in file order
    lines += ["MOTION", f"Frames: {F + 1}", "Frame Time: 0.00833333"]
    lines += [" ".join(_num(v, 12) for v in row) for row in table]
    return "\n".join(lines) + "\n"


def split_evenly(ch: Character, X: np.ndarray) -> np.ndarray:
    """Poses whose lower spine and lower neck turn exactly half-way (in world rotation,
    since the T-pose) between their parent and the next joint up, as the Daz converter
    assumes for the joints the Daz figure lacks; everything from the upper joint on keeps
    its world rotation."""
    from core.body.kinematics import local_rotations_batch
    from core.retarget.retarget import project_joint, tpose

    X = np.array(np.atleast_2d(X), dtype=float)
    WT = forward(ch, tpose(ch)).rotations
    for low, up in (("lowerback", "upperback"), ("lowerneck", "upperneck")):
        j, k = ch.joint_index(low), ch.joint_index(up)
        p = ch.joints[j].parent
        _, W = forward_batch_with_rotations(ch, X)
        Dp = W[:, p] @ WT[p].T
        Dk = W[:, k] @ WT[k].T
        half = Rotation.from_matrix(np.einsum("fji,fjk->fik", Dp, Dk)).as_rotvec() * 0.5
        Wj = Dp @ Rotation.from_rotvec(half).as_matrix() @ WT[j]
        Aj = np.einsum("fji,fjk->fik", W[:, p], Wj)
        Ak = np.einsum("fji,fjk->fik", Wj, W[:, k])
        for jj, A in ((j, Aj), (k, Ak)):
            sl = ch.coords_of(ch.joints[jj].name)
            X[:, 6 + sl.start : 6 + sl.stop] = project_joint(ch, jj, A)
        assert np.allclose(local_rotations_batch(ch, X)[:, k], Ak, atol=1e-9)
    return X


def smooth_motion(keys: np.ndarray, per: int) -> np.ndarray:
    """Poses ``(len(keys) - 1) * per + 1``: key poses joined smoothly (joint coordinates
    and the root's position linearly, its orientation by slerp), so the motion goes on
    from frame to frame as captured motion does (random poses jump every frame)."""
    out = []
    for a, b in zip(keys[:-1], keys[1:], strict=True):
        ra = Rotation.from_rotvec(a[3:6])
        rel = (ra.inv() * Rotation.from_rotvec(b[3:6])).as_rotvec()
        for t in np.linspace(0.0, 1.0, per, endpoint=False):
            x = (1 - t) * a + t * b
            x[3:6] = (ra * Rotation.from_rotvec(t * rel)).as_rotvec()
            out.append(x)
    out.append(keys[-1])
    return np.array(out)
