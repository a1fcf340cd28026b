"""Character motion written onto other skeletons, as other tools write BVH.

A :class:`Figure` is a foreign skeleton: its own joint names (a naming scheme of
:mod:`core.retarget.schemes` or any other), hierarchy, proportions, rest pose (T- or
A-pose, in the zero pose or as a first frame with the zero pose elsewhere), channel
order, unit and up axis, with the joints such skeletons carry and the character
lacks (twist segments, roll bones, fingers, end joints). :func:`figure_bvh` writes
character poses onto it: every figure joint turns in the world as a character joint
turns since the figure's rest (``W_fig(f) = W_char(f) W_char(rest)^T W_fig(rest)``),
so reading the file back (:func:`core.retarget.retarget.bvh_to_poses`) must give the
same poses wherever the figure can hold them.

Used to test retargeting and to make foreign test sets from held-out motion
(``posetrace data write-foreign``): there is no foreign motion capture in the data,
so the one foreign capture the evaluation can use is CMU motion on these figures.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character


@dataclass(frozen=True)
class FigureJoint:
    """One joint of a figure.

    ``at``: where it sits at the rest, a point on a character bone (joint, fraction
    of its bone). ``follows``: the character joint whose world rotation it makes
    (None: rigid on its parent). ``twist``: an extra turn about its own bone that
    varies in time (degrees, amplitude), as twist segments and fingers do.
    ``scale``: proportions group (``"legs"`` or ``"upper"``). ``end``: an End Site
    at this point of a character bone (leaves without one get a short End Site).
    """

    name: str
    parent: str | None
    follows: str | None
    at: tuple[str, float]
    twist: float = 0.0
    scale: str = "upper"
    end: tuple[str, float] | None = None
    positions: bool = False  # position channels (besides the root's)
    static: bool = False  # stays at the origin, unrotated (a root joint on the floor)


@dataclass(frozen=True)
class Figure:
    name: str
    joints: tuple[FigureJoint, ...]
    rest: str = "tpose"  # "tpose" | "apose" (arms this many degrees below level: arm_drop)
    arm_drop: float = 45.0
    #: "offsets": the zero pose is the rest; "frame": the rest is frame 0; "none": the rest
    #: is in no frame (with ``orient``, the zero pose is then no T-pose either)
    rest_in: str = "offsets"
    rest_turn: float = 0.0  # "frame": the zero pose's joints turned up to this (degrees)
    lying: bool = False  # the zero pose lies along +X; the hips' channels stand it up
    order: str = "ZXY"  # rotation channel order
    unit: float = 100.0  # file units per metre
    up: str = "y"
    legs: float = 1.0  # leg and pelvis proportions (x the character's)
    upper: float = 1.0  # spine, arms, head proportions
    #: each joint's frame at the rest: "world" (world-aligned, the zero pose is the rest),
    #: "x" or "y" (its bone along local +X, as Maya and MotionBuilder studios orient
    #: joints, or +Y, as Blender and Mixamo's FBX do: the zero pose is then a line)
    orient: str = "world"
    #: "character": the figure's elbows flex about the character's axis (30 degrees from
    #: vertical in its T-pose); "vertical": about the vertical of the figure's rest, as
    #: Mixamo's and most rigs' elbows do (its upper arms twisted from the character's)
    elbow_axis: str = "character"
    note: str = ""
    names: tuple[str, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(j.name for j in self.joints))
        for j in self.joints:
            if j.parent is not None and j.parent not in self.names[: self.names.index(j.name)]:
                raise ValueError(f"figure {self.name}: {j.name}'s parent {j.parent} comes later")


def figure_rest_pose(ch: Character, fig: Figure) -> np.ndarray:
    """The character standing in the figure's rest (standard T-pose or an A-pose)."""
    from core.body.kinematics import local_rotations_batch
    from core.retarget.common import project_local_rotations, standard_tpose

    x = standard_tpose(ch)
    if fig.rest == "apose":
        A = local_rotations_batch(ch, x)
        for name, sign in (("lhumerus", -1.0), ("rhumerus", 1.0)):
            j = ch.joint_index(name)
            A[0, j] = (
                Rotation.from_euler("z", sign * fig.arm_drop, degrees=True).as_matrix() @ A[0, j]
            )
        x = x.copy()
        x[6:] = project_local_rotations(ch, A)[0]
    elif fig.rest != "tpose":
        raise ValueError(f"figure rest must be 'tpose' or 'apose', not {fig.rest!r}")
    return x


def _char_point(P, W, ch: Character, spec: tuple[str, float]) -> np.ndarray:
    j = ch.joint_index(spec[0])
    return P[..., j, :] + spec[1] * np.einsum("...ab,b->...a", W[..., j, :, :], ch.joints[j].bone)


def figure_bvh(
    ch: Character,
    X: np.ndarray,
    fig: Figure,
    fps: float = 30.0,
    seed: int = 0,
) -> str:
    """BVH text of character poses X (F, 6+D) on figure ``fig``."""
    from core.body.kinematics import forward_batch_with_rotations

    X = np.atleast_2d(np.asarray(X, dtype=float))
    rng = np.random.default_rng(seed)
    xr = figure_rest_pose(ch, fig)
    PR, WR = forward_batch_with_rotations(ch, xr[None])
    PR, WR = PR[0], WR[0]
    Pc, Wc = forward_batch_with_rotations(ch, X)
    F = len(X)
    names = list(fig.names)
    par = [names.index(j.parent) if j.parent else -1 for j in fig.joints]
    k = {"legs": fig.legs, "upper": fig.upper}
    # rest positions of the figure: the character's rest points, each group scaled
    Prest = np.zeros((len(names), 3))
    for s, j in enumerate(fig.joints):
        p = _char_point(PR, WR, ch, j.at)
        if j.static:
            Prest[s] = 0.0
        elif par[s] < 0 or fig.joints[par[s]].static:
            Prest[s] = fig.legs * p
        else:
            q = _char_point(PR, WR, ch, fig.joints[par[s]].at)
            Prest[s] = Prest[par[s]] + k[j.scale] * (p - q)
    # the figure's world orientation at the rest (identity: the zero pose is the rest)
    Grest = np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy()
    if fig.rest_in == "frame":
        v = Rotation.random(len(names), random_state=int(rng.integers(1 << 31))).as_rotvec()
        v *= np.deg2rad(fig.rest_turn) * rng.uniform(0.3, 1.0, (len(names), 1)) / np.pi
        Grest = Rotation.from_rotvec(v).as_matrix()
    elif fig.rest_in not in ("offsets", "none"):
        raise ValueError(f"rest_in must be 'offsets', 'frame' or 'none', not {fig.rest_in!r}")
    if fig.orient != "world":
        Grest = _bone_frames(fig, par, Prest, PR, WR, ch) @ Grest
    # the figure's own rest (written as frame 0): its elbows flex about its vertical; the
    # character's T-pose corresponds to it with the upper arms twisted (Grest)
    Gframe = Grest
    if fig.elbow_axis == "vertical":
        Grest = _elbow_twists(ch, fig, PR, WR) @ Grest
    elif fig.elbow_axis != "character":
        raise ValueError(f"elbow_axis must be 'character' or 'vertical', not {fig.elbow_axis!r}")
    if fig.lying:
        Grest = Rotation.from_euler("z", 90, degrees=True).as_matrix() @ Grest
        Gframe = Rotation.from_euler("z", 90, degrees=True).as_matrix() @ Gframe
    # world rotations per frame: as the followed character joint turned since the rest
    t = np.arange(F) / max(fps, 1e-9)
    Wf = np.zeros((F, len(names), 3, 3))
    blends = _chain_blends(ch, fig, PR, WR)
    for s, j in enumerate(fig.joints):
        c = j.follows
        if j.static:
            Wf[:, s] = Grest[s]
            continue
        if c is None:
            p = par[s]
            Wf[:, s] = (Wf[:, p] @ (Grest[p].T @ Grest[s])) if p >= 0 else Grest[s]
            continue
        if c in ("spine", "neck"):
            D = _blend(Wc, WR, ch, blends[s])
            ci = None
        else:
            ci = ch.joint_index(c)
            D = Wc[:, ci] @ WR[ci].T
        R = np.broadcast_to(np.eye(3), (F, 3, 3))
        if j.twist:
            kids = [q for q in range(len(names)) if par[q] == s]
            axis = Prest[kids[0]] - Prest[s] if kids or ci is None else WR[ci] @ ch.joints[ci].bone
            axis = axis / np.linalg.norm(axis)
            ang = np.deg2rad(j.twist) * np.sin(
                2 * np.pi * (0.3 + 0.2 * rng.random()) * t + rng.uniform(0, 6)
            )
            R = Rotation.from_rotvec(ang[:, None] * axis).as_matrix()
        Wf[:, s] = D @ R @ Grest[s]
    # positions of joints with position channels (the root, and any asked for)
    Pf = np.zeros((F, len(names), 3))
    for s, j in enumerate(fig.joints):
        if j.static:
            continue
        if par[s] < 0 or j.positions or fig.joints[par[s]].static:
            # a point on the character, scaled with the legs (as the root path is)
            ci = ch.joint_index(j.at[0])
            D = Wc[:, ci] @ WR[ci].T
            p_rest = _char_point(PR, WR, ch, j.at)
            Pf[:, s] = fig.legs * (_char_point(Pc, Wc, ch, j.at) - D @ p_rest) + D @ Prest[s]
        else:
            off = Grest[par[s]].T @ (Prest[s] - Prest[par[s]])
            Pf[:, s] = Pf[:, par[s]] + Wf[:, par[s]] @ off
    frames_W, frames_P = Wf, Pf
    if fig.rest_in == "frame":  # the rest as frame 0
        frames_W = np.concatenate([Gframe[None], Wf])
        frames_P = np.concatenate([Prest[None], Pf])
    # up axis (a Z-up file: the same figure, every vector and rotation in Z-up
    # coordinates, so its zero pose stands along +Z) and unit
    M = np.eye(3) if fig.up == "y" else np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    frames_W = np.einsum("ab,fjbc,dc->fjad", M, frames_W, M)
    Grest_f = np.einsum("ab,jbc,dc->jad", M, Grest, M)
    frames_P = frames_P @ M.T * fig.unit
    Prest_f = Prest @ M.T * fig.unit
    offsets = np.zeros((len(names), 3))
    for s in range(len(names)):
        if par[s] >= 0:
            offsets[s] = Grest_f[par[s]].T @ (Prest_f[s] - Prest_f[par[s]])
        else:
            offsets[s] = Prest_f[s]
    ends: list[np.ndarray | None] = [None] * len(names)
    for s, j in enumerate(fig.joints):
        if j.end is not None:
            e = _char_point(PR, WR, ch, j.end)
            ends[s] = (
                Grest_f[s].T @ (M @ (k[j.scale] * (e - _char_point(PR, WR, ch, j.at)))) * fig.unit
            )
        elif not any(p == s for p in par):
            ends[s] = np.array([0.0, 2.0, 0.0])
    return _format(fig, names, par, offsets, ends, frames_P, frames_W, fps)


def _bone_frames(fig: Figure, par, Prest, PR, WR, ch: Character) -> np.ndarray:
    """Each joint's frame at the rest with its bone along local +X or +Y (``fig.orient``),
    (J, 3, 3): the bone towards its first child (a leaf: its character bone); the next
    axis (Z) towards the world's forward (+Z), or up (+Y) for a bone along Z (the feet)."""
    if fig.orient not in ("x", "y"):
        raise ValueError(f"orient must be 'world', 'x' or 'y', not {fig.orient!r}")
    out = np.broadcast_to(np.eye(3), (len(fig.joints), 3, 3)).copy()
    for s, j in enumerate(fig.joints):
        if j.static:
            continue
        kids = [q for q in range(len(fig.joints)) if par[q] == s]
        if kids:
            t = Prest[kids[0]] - Prest[s]
        else:
            c = ch.joint_index(j.at[0])
            t = WR[c] @ ch.joints[c].bone
        if np.linalg.norm(t) < 1e-9:
            continue
        t = t / np.linalg.norm(t)
        r = np.array([0.0, 0.0, 1.0]) if abs(t[2]) < 0.85 else np.array([0.0, 1.0, 0.0])
        z = r - np.dot(r, t) * t
        z /= np.linalg.norm(z)
        if fig.orient == "x":
            out[s] = np.column_stack([t, np.cross(z, t), z])
        else:
            out[s] = np.column_stack([np.cross(t, z), t, z])
    return out


def _elbow_twists(ch: Character, fig: Figure, PR, WR) -> np.ndarray:
    """(J, 3, 3) world twists about each upper arm at the rest for the figure joints of
    the arms (those following a humerus or radius), turning the character's elbow axis
    onto the vertical (of the plane across the bone): the figure's elbows then flex
    about its rest's vertical while its joints go where the character's go."""
    out = np.broadcast_to(np.eye(3), (len(fig.joints), 3, 3)).copy()
    for c in "lr":
        hum, rad = ch.joint_index(f"{c}humerus"), ch.joint_index(f"{c}radius")
        jr = ch.joints[rad]
        a = WR[hum] @ jr.frame[:, "xyz".index(jr.axes)]
        t = WR[hum] @ ch.joints[hum].bone
        t = t / np.linalg.norm(t)
        v = np.array([0.0, 1.0, 0.0]) - t[1] * t
        v = v / np.linalg.norm(v)
        if np.dot(v, a) < 0:
            v = -v
        phi = np.arctan2(np.dot(t, np.cross(v, a)), np.dot(v, a))
        Tw = Rotation.from_rotvec(phi * t).as_matrix()  # takes v onto a
        for s, j in enumerate(fig.joints):
            if j.follows in (f"{c}humerus", f"{c}radius"):
                out[s] = Tw
    return out


def _format(fig, names, par, offsets, ends, Pf, Wf, fps) -> str:
    F = Pf.shape[0]
    order = fig.order.upper()
    rot = " ".join(f"{a}rotation" for a in order)
    cols: list[np.ndarray] = []
    lines = ["HIERARCHY"]

    def num(v: float) -> str:
        return f"{float(v) + 0.0:.10g}"

    def local(s: int) -> np.ndarray:
        return Wf[:, s] if par[s] < 0 else np.einsum("fji,fjk->fik", Wf[:, par[s]], Wf[:, s])

    def emit(s: int, depth: int) -> None:
        tab = "\t" * depth
        j = fig.joints[s]
        lines.append(f"{tab}{'ROOT' if par[s] < 0 else 'JOINT'} {names[s]}")
        lines.append(f"{tab}{{")
        lines.append(f"{tab}\tOFFSET " + " ".join(num(v) for v in offsets[s]))
        if par[s] < 0 or j.positions:
            lines.append(f"{tab}\tCHANNELS 6 Xposition Yposition Zposition {rot}")
            if par[s] < 0:
                cols.append(Pf[:, s])
            else:
                d = Pf[:, s] - Pf[:, par[s]]
                cols.append(np.einsum("fji,fj->fi", Wf[:, par[s]], d))
        else:
            lines.append(f"{tab}\tCHANNELS 3 {rot}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            cols.append(Rotation.from_matrix(local(s)).as_euler(order, degrees=True))
        if ends[s] is not None:
            lines.extend(
                [
                    f"{tab}\tEnd Site",
                    f"{tab}\t{{",
                    f"{tab}\t\tOFFSET " + " ".join(num(v) for v in ends[s]),
                    f"{tab}\t}}",
                ]
            )
        for c in [q for q in range(len(names)) if par[q] == s]:
            emit(c, depth + 1)
        lines.append(f"{tab}}}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {F}", f"Frame Time: {1.0 / fps:.9g}"]
    table = np.concatenate(cols, axis=1) if cols else np.zeros((F, 0))
    lines += [" ".join(num(v) for v in row) for row in table]
    return "\n".join(lines) + "\n"


#: The character's chains figure spines and necks are spread over (as the reader does).
_TORSO = ("lowerback", "upperback", "thorax", "lowerneck")
_NECK = ("lowerneck", "upperneck", "head")


def _chain_blends(ch: Character, fig: Figure, PR, WR) -> dict[int, list[tuple[str, float]]]:
    """For figure joints that follow ``"spine"`` or ``"neck"``: the character bones
    their bone overlaps (by arc length along the character's chain), with weights."""
    names = list(fig.names)
    par = [names.index(j.parent) if j.parent else -1 for j in fig.joints]
    out: dict[int, list[tuple[str, float]]] = {}
    for kind, chain in (("spine", _TORSO), ("neck", _NECK)):
        members = [s for s, j in enumerate(fig.joints) if j.follows == kind]
        if not members:
            continue
        cpos = np.array([PR[ch.joint_index(n)] for n in chain])
        seg = np.linalg.norm(np.diff(cpos, axis=0), axis=1)
        tc = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
        first = members[0]
        start = par[first]  # the hips (torso) or the last spine joint (neck)
        nodes = ([start] if kind == "spine" else []) + members
        # the chain's end: the first child of the last member that is not a member
        last = members[-1]
        kids = [q for q in range(len(names)) if par[q] == last and q not in members]
        ends = [q for q in kids if fig.joints[q].follows in ("neck", "head")] or kids
        nodes.append(ends[0])

        # anchored as the reader anchors them: the hips (or the first neck joint) at the
        # chain's start, the first neck joint (or the head) at its end
        ts = [_chain_fraction(_char_point(PR, WR, ch, fig.joints[s].at), cpos, tc) for s in nodes]
        ts[0], ts[-1] = 0.0, 1.0
        for i, s in enumerate(nodes[:-1]):
            if fig.joints[s].follows != kind:
                continue
            a, b = ts[i], max(ts[i + 1], ts[i])
            w = [max(0.0, min(b, tc[k + 1]) - max(a, tc[k])) for k in range(len(seg))]
            if sum(w) <= 0:
                k = int(np.clip(np.searchsorted(tc, a, side="right") - 1, 0, len(seg) - 1))
                w = [1.0 if q == k else 0.0 for q in range(len(seg))]
            tot = sum(w)
            out[s] = [(chain[k], wk / tot) for k, wk in enumerate(w) if wk / tot > 1e-9]
    return out


def _chain_fraction(p: np.ndarray, cpos: np.ndarray, tc: np.ndarray) -> float:
    """Arc-length fraction of the point of a polyline (``cpos``, fractions ``tc`` at its
    vertices) nearest to ``p``."""
    best, tb = np.inf, 0.0
    for k in range(len(cpos) - 1):
        d = cpos[k + 1] - cpos[k]
        u = float(np.clip(np.dot(p - cpos[k], d) / np.dot(d, d), 0.0, 1.0))
        dist = np.linalg.norm(cpos[k] + u * d - p)
        if dist < best:
            best, tb = dist, tc[k] + u * (tc[k + 1] - tc[k])
    return tb


def _blend(Wc, WR, ch: Character, weights: list[tuple[str, float]]) -> np.ndarray:
    """Weighted turn (F, 3, 3) of character joints since the rest (sequential slerp)."""
    from core.retarget.common import slerp_world

    D, acc = None, 0.0
    for name, w in weights:
        ci = ch.joint_index(name)
        Dk = Wc[:, ci] @ WR[ci].T
        acc += w
        D = Dk if D is None else slerp_world(D, Dk, w / acc)
    return D


# --- humanoid figures -------------------------------------------------------------------

SidedNames = dict[str, str]  # part -> name template with {S}/{s}/{Side} (see schemes._sided)


def humanoid(
    name: str,
    *,
    hips: str,
    spine: Sequence[tuple[str, tuple[str, float], str]],
    neck: Sequence[tuple[str, tuple[str, float], str]],
    head: str,
    limbs: SidedNames,
    head_end: str | None = None,
    root: str | None = None,
    hips_at: tuple[str, float] = ("root", 0.0),
    hips_positions: bool = False,
    twist: float = 35.0,
    **kw,
) -> Figure:
    """A humanoid figure from joint names.

    ``spine`` and ``neck``: (name, where it sits on the character, character joint it
    turns with), from the hips up. ``limbs``: part -> name template (``{S}`` L/R,
    ``{s}`` l/r, ``{Side}`` Left/Right) for ``shoulder upperarm forearm hand thigh
    shin foot`` and, when present, ``toe``, ``toe_end``, in-chain twist segments
    ``upperarm_seg forearm_seg thigh_seg shin_seg`` (Rigify's ``.001``: the upper arm
    and thigh segments next to the shoulder and hip turn with extra twist, the forearm
    and shin segments next to the wrist and ankle too), twist leaves ``upperarm_twist
    forearm_twist thigh_twist calf_twist`` (Unreal), fingers ``index middle thumb``,
    ``pelvis`` (a bone on the hips) and ``hipjoint`` (a joint at the hips that the thigh
    hangs from, as in CMU's conversions). ``root``: a static root joint on the floor
    with the hips below it (``hips_positions``: the hips carry position channels).
    Other keywords go to :class:`Figure`.
    """
    J: list[FigureJoint] = []
    if root is not None:
        J.append(FigureJoint(root, None, None, ("root", 0.0), static=True))
    J.append(FigureJoint(hips, root, "root", hips_at, scale="legs", positions=hips_positions))
    prev = hips
    for n, at, follows in spine:
        J.append(FigureJoint(n, prev, follows, at))
        prev = n
    chest = prev
    for n, at, follows in neck:
        J.append(FigureJoint(n, prev, follows, at))
        prev = n
    J.append(
        FigureJoint(head, prev, "head", ("head", 0.0), end=None if head_end else ("head", 1.0))
    )
    if head_end:
        J.append(FigureJoint(head_end, head, "head", ("head", 1.0)))
    for S, Side, c in (("L", "Left", "l"), ("R", "Right", "r")):

        def nm(part: str, S: str = S, Side: str = Side) -> str | None:
            t = limbs.get(part)
            return None if t is None else t.format(S=S, s=S.lower(), Side=Side, side=Side.lower())

        J.append(FigureJoint(nm("shoulder"), chest, None, (f"{c}clavicle", 0.0)))
        seg = nm("upperarm_seg")
        J.append(
            FigureJoint(
                nm("upperarm"),
                nm("shoulder"),
                f"{c}humerus",
                (f"{c}humerus", 0.0),
                twist=twist if seg else 0.0,
            )
        )
        if seg:
            J.append(FigureJoint(seg, nm("upperarm"), f"{c}humerus", (f"{c}humerus", 0.5)))
        if nm("upperarm_twist"):
            J.append(
                FigureJoint(
                    nm("upperarm_twist"),
                    nm("upperarm"),
                    f"{c}humerus",
                    (f"{c}humerus", 0.4),
                    twist=twist,
                )
            )
        J.append(
            FigureJoint(nm("forearm"), seg or nm("upperarm"), f"{c}radius", (f"{c}radius", 0.0))
        )
        fseg = nm("forearm_seg")
        if fseg:
            J.append(
                FigureJoint(fseg, nm("forearm"), f"{c}radius", (f"{c}radius", 0.6), twist=twist)
            )
        if nm("forearm_twist"):
            J.append(
                FigureJoint(
                    nm("forearm_twist"),
                    nm("forearm"),
                    f"{c}radius",
                    (f"{c}radius", 0.7),
                    twist=twist,
                )
            )
        J.append(FigureJoint(nm("hand"), fseg or nm("forearm"), f"{c}radius", (f"{c}hand", 0.0)))
        for k, (part, bone, frac) in enumerate(
            (("index", "fingers", 0.0), ("middle", "fingers", 0.3), ("thumb", "thumb", 0.0))
        ):
            if nm(part):
                J.append(
                    FigureJoint(
                        nm(part),
                        nm("hand"),
                        f"{c}radius",
                        (f"{c}{bone}", frac),
                        twist=15.0 + 5 * k,
                        end=(f"{c}{bone}", 1.0),
                    )
                )
        if nm("pelvis"):
            J.append(FigureJoint(nm("pelvis"), hips, "root", (f"{c}hipjoint", 0.5), scale="legs"))
        tseg = nm("thigh_seg")
        if nm("hipjoint"):  # a joint at the hips the thigh hangs from (CMU's LHipJoint)
            J.append(FigureJoint(nm("hipjoint"), hips, None, ("root", 0.0), scale="legs"))
        J.append(
            FigureJoint(
                nm("thigh"),
                nm("hipjoint") or hips,
                f"{c}femur",
                (f"{c}femur", 0.0),
                scale="legs",
                twist=twist if tseg else 0.0,
            )
        )
        if tseg:
            J.append(FigureJoint(tseg, nm("thigh"), f"{c}femur", (f"{c}femur", 0.5), scale="legs"))
        if nm("thigh_twist"):
            J.append(
                FigureJoint(
                    nm("thigh_twist"),
                    nm("thigh"),
                    f"{c}femur",
                    (f"{c}femur", 0.4),
                    scale="legs",
                    twist=twist,
                )
            )
        J.append(
            FigureJoint(
                nm("shin"), tseg or nm("thigh"), f"{c}tibia", (f"{c}tibia", 0.0), scale="legs"
            )
        )
        sseg = nm("shin_seg")
        if sseg:
            J.append(
                FigureJoint(
                    sseg, nm("shin"), f"{c}tibia", (f"{c}tibia", 0.5), scale="legs", twist=twist
                )
            )
        if nm("calf_twist"):
            J.append(
                FigureJoint(
                    nm("calf_twist"),
                    nm("shin"),
                    f"{c}tibia",
                    (f"{c}tibia", 0.4),
                    scale="legs",
                    twist=twist,
                )
            )
        toe = nm("toe")
        J.append(FigureJoint(nm("foot"), sseg or nm("shin"), f"{c}foot", (f"{c}foot", 0.0), scale="legs",
                             end=None if toe else (f"{c}toes", 0.0)))  # fmt: skip
        if toe:
            te = nm("toe_end")
            J.append(
                FigureJoint(
                    toe,
                    nm("foot"),
                    f"{c}foot",
                    (f"{c}toes", 0.0),
                    scale="legs",
                    end=None if te else (f"{c}toes", 1.0),
                )
            )
            if te:
                J.append(FigureJoint(te, toe, f"{c}foot", (f"{c}toes", 1.0), scale="legs"))
    return Figure(name, tuple(J), **kw)


#: Foreign figures the evaluation's foreign test sets are written on (``posetrace data
#: write-foreign``). Realistic on purpose: their spines bend where such skeletons bend,
#: not where the character's do, so reading them back loses what the figure cannot
#: hold, as it would with a real capture on that skeleton.
FIGURES: dict[str, Figure] = {
    f.name: f
    for f in (
        humanoid(
            "mixamo-apose",
            hips="mixamorig:Hips",
            spine=[("mixamorig:Spine", ("lowerback", 0.55), "spine"),
                   ("mixamorig:Spine1", ("upperback", 0.6), "spine"),
                   ("mixamorig:Spine2", ("thorax", 0.5), "spine")],
            neck=[("mixamorig:Neck", ("lowerneck", 0.3), "neck")],
            head="mixamorig:Head",
            head_end="mixamorig:HeadTop_End",
            limbs={"shoulder": "mixamorig:{Side}Shoulder", "upperarm": "mixamorig:{Side}Arm",
                   "forearm": "mixamorig:{Side}ForeArm", "hand": "mixamorig:{Side}Hand",
                   "index": "mixamorig:{Side}HandIndex1", "middle": "mixamorig:{Side}HandMiddle1",
                   "thumb": "mixamorig:{Side}HandThumb1", "thigh": "mixamorig:{Side}UpLeg",
                   "shin": "mixamorig:{Side}Leg", "foot": "mixamorig:{Side}Foot",
                   "toe": "mixamorig:{Side}ToeBase", "toe_end": "mixamorig:{Side}Toe_End"},
            rest="apose", arm_drop=45.0, order="ZXY", unit=100.0, legs=1.06, upper=0.95,
            note="Mixamo names, A-pose rest (arms 45 degrees down) in the zero pose, cm, "
            "ZXY, legs 6% longer, upper body 5% shorter, fingers and end joints",
        ),
        humanoid(
            "unreal-zup",
            hips="pelvis",
            root="root",
            hips_positions=True,
            spine=[("spine_01", ("lowerback", 0.3), "spine"),
                   ("spine_02", ("lowerback", 0.9), "spine"),
                   ("spine_03", ("upperback", 0.5), "spine"),
                   ("spine_04", ("thorax", 0.2), "spine"),
                   ("spine_05", ("thorax", 0.7), "spine")],
            neck=[("neck_01", ("lowerneck", 0.1), "neck"),
                  ("neck_02", ("upperneck", 0.2), "neck")],
            head="head",
            limbs={"shoulder": "clavicle_{s}", "upperarm": "upperarm_{s}",
                   "upperarm_twist": "upperarm_twist_01_{s}", "forearm": "lowerarm_{s}",
                   "forearm_twist": "lowerarm_twist_01_{s}", "hand": "hand_{s}",
                   "index": "index_01_{s}", "thumb": "thumb_01_{s}", "thigh": "thigh_{s}",
                   "thigh_twist": "thigh_twist_01_{s}", "shin": "calf_{s}",
                   "calf_twist": "calf_twist_01_{s}", "foot": "foot_{s}", "toe": "ball_{s}"},
            rest="tpose", order="XYZ", unit=100.0, up="z", legs=0.93, upper=1.04,
            note="Unreal mannequin names, Z up, T-pose rest in the zero pose, cm, XYZ, a "
            "static root on the floor with the pelvis carrying position channels, twist "
            "leaves on arms and legs, five spine and two neck joints",
        ),
        humanoid(
            "rigify-restframe",
            hips="DEF-spine",
            spine=[("DEF-spine.001", ("lowerback", 0.4), "spine"),
                   ("DEF-spine.002", ("upperback", 0.3), "spine"),
                   ("DEF-spine.003", ("thorax", 0.3), "spine")],
            neck=[("DEF-spine.004", ("lowerneck", 0.0), "neck"),
                  ("DEF-spine.005", ("upperneck", 0.0), "neck")],
            head="DEF-spine.006",
            limbs={"shoulder": "DEF-shoulder.{S}", "upperarm": "DEF-upper_arm.{S}",
                   "upperarm_seg": "DEF-upper_arm.{S}.001", "forearm": "DEF-forearm.{S}",
                   "forearm_seg": "DEF-forearm.{S}.001", "hand": "DEF-hand.{S}",
                   "index": "DEF-f_index.01.{S}", "thumb": "DEF-thumb.01.{S}",
                   "pelvis": "DEF-pelvis.{S}", "thigh": "DEF-thigh.{S}",
                   "thigh_seg": "DEF-thigh.{S}.001", "shin": "DEF-shin.{S}",
                   "shin_seg": "DEF-shin.{S}.001", "foot": "DEF-foot.{S}", "toe": "DEF-toe.{S}"},
            rest="tpose", rest_in="frame", rest_turn=70.0, order="YXZ", unit=1.0,
            legs=1.0, upper=1.08,
            note="Rigify deform bones, metres, YXZ, the T-pose as frame 0 and the zero pose "
            "elsewhere (joints turned up to 70 degrees), twist segments in the arm and leg "
            "chains, upper body 8% longer",
        ),
        humanoid(
            "unity-jointroot",
            hips="Hips",
            root="joint_Root",
            hips_positions=True,
            spine=[("Spine", ("lowerback", 0.7), "spine"),
                   ("Chest", ("thorax", 0.0), "spine")],
            neck=[("Neck", ("lowerneck", 0.2), "neck")],
            head="Head",
            limbs={"shoulder": "Shoulder_{S}", "upperarm": "UpperArm_{S}",
                   "forearm": "LowerArm_{S}", "hand": "Hand_{S}", "thigh": "UpperLeg_{S}",
                   "shin": "LowerLeg_{S}", "foot": "Foot_{S}", "toe": "Toes_{S}"},
            rest="tpose", order="ZXY", unit=100.0, legs=0.97, upper=0.97,
            note="a research set's skeleton: joint_Root + Hips/Spine/Chest/Neck/Head, "
            "UpperArm_L ..., cm, ZXY, 30 fps, T-pose in the zero pose, the hips carrying "
            "position channels under a static joint_Root",
        ),
        humanoid(
            "biovision-inch",
            hips="Hips",
            spine=[("Chest", ("upperback", 0.3), "spine")],
            neck=[("Neck", ("lowerneck", 0.0), "neck")],
            head="Head",
            limbs={"shoulder": "{Side}Collar", "upperarm": "{Side}UpArm",
                   "forearm": "{Side}LowArm", "hand": "{Side}Hand", "thigh": "{Side}UpLeg",
                   "shin": "{Side}LowLeg", "foot": "{Side}Foot"},
            rest="tpose", order="YXZ", unit=1 / 0.0254, legs=1.03, upper=1.1,
            note="Biovision names, inches, YXZ, T-pose zero pose, one chest and one neck "
            "joint (the fewest of all), no toes",
        ),
    )
}  # fmt: skip
