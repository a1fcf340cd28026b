"""BVH of any skeleton onto the character: joints by name, world rotations calibrated
on a rest pose (docs/mocap.md, "How a foreign skeleton is read")."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.retarget.common import (
    angle,
    project_world_rotations,
    slerp_world,
    standard_tpose,
    swing,
    unit,
)
from core.retarget.rest import TO_Y_UP, end_point, pick_rest, up_axis, zero_pose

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


def path_to(parents: np.ndarray, top: int, bottom: int) -> list[int] | None:
    """Joints from ``bottom`` up to ``top`` (inclusive, top first), or None if not below."""
    path, j = [], top
    while j >= 0:
        path.append(int(j))
        if j == bottom:
            return path[::-1]
        j = int(parents[j])
    return None


def chain_plan(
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


def polyline_point(pos: np.ndarray, t: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    c = np.concatenate([[0.0], np.cumsum(seg)])
    if c[-1] <= 0:
        return pos[0].copy()
    t = float(np.clip(t, 0.0, 1.0)) * c[-1]
    k = int(np.clip(np.searchsorted(c, t, side="right") - 1, 0, len(seg) - 1))
    w = (t - c[k]) / seg[k] if seg[k] > 0 else 0.0
    return pos[k] + w * (pos[k + 1] - pos[k])


def unit_guess(leg_file: float, leg_char: float) -> str:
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

    Calibration on a rest pose (the zero pose or a frame: :func:`pick_rest`): the
    character's :func:`standard_tpose` is turned as a whole onto the source's rest
    (G, least squares over the directions from the hips to the hip joints, shoulders
    and head), then each bone is swung (the smallest rotation) onto the source bone's
    rest direction, W_cal. A character bone
    then turns in the world as its source bone turned since the rest:
    W_char(f) = W_src(f) W_src(rest)^T W_cal. Twist about a bone is the rest's, so a
    rest whose twists differ from the standard T-pose's (palms down, knees and feet
    forward) turns those bones by the difference. Spines and necks with another number
    of bones are spread by arc length (:func:`chain_plan`); an upper arm or thigh split
    into twist segments takes the segment next to the elbow or knee. Hands, fingers,
    toes, clavicles and twist bones are not read (the character's are rigid). The root
    follows the source's hip joints, scaled by leg length (any unit). The world's up
    axis (``up``: "y" or "z"; None: from the motion, :func:`up_axis`).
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
    P0 = zero_pose(sk)
    up, M = up_axis(P, sm, P0, up)
    P = P @ M.T
    W = np.einsum("ab,fjbc->fjac", M, W)
    P0 = P0 @ M.T
    ref, rest_desc, rest_measures = pick_rest(motion, sm, P, P0, rest_frame)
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
    a = unit(np.array([Pr[role(r)] - Pr[role("hips")] for _c, r in pairs]))
    b = unit(np.array([pT[J(c)] - pT[0] for c, _r in pairs]))
    G = Rotation.align_vectors(a, b)[0].as_matrix()

    drivers: dict[str, tuple] = {"root": ("share", role("hips"), 1, 1)}
    dirs: dict[str, np.ndarray | None] = {"root": None}
    # limbs: the source bone, and where it points at the rest
    for cname, (r_self, r_to) in CHAR_LIMBS.items():
        s = role(r_self)
        to = role(r_to)
        rot_src = s
        if cname[1:] in ("humerus", "femur") and to is not None:
            path = path_to(sk.parents, int(sk.parents[to]), s)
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
            ends = end_point(sk, Pr, Wr, s)
            dirs[cname] = ends[0] - Pr[s] if len(ends) == 1 else None
    # spine and neck: spread by arc length
    hips, head = role("hips"), role("head")
    path = path_to(sk.parents, head, hips)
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
            plan = chain_plan(nodes, src_pos, cpos)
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
            d_src = polyline_point(src_pos, tc[i1]) - polyline_point(src_pos, tc[i0])
            dirs[cname] = (d_src, cpos[i1] - cpos[i0])
    drivers["head"] = ("share", head, 1, 1)
    ends = end_point(sk, Pr, Wr, head)
    neck_dir = Pr[head] - Pr[torso_nodes[-1] if not neck else neck_nodes[-2]]
    best = max(ends, key=lambda e: float(np.dot(unit(e - Pr[head]), unit(neck_dir))), default=None)
    dirs["head"] = (
        best - Pr[head]
        if best is not None and float(np.dot(unit(best - Pr[head]), unit(neck_dir))) > 0.7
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
                base = swing(G @ d_char, d_src) @ base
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
            unit=unit_guess(leg_src, leg_char),
            metres_per_file_unit=round(scale, 6),
        )
    return X


def zero_pose_geometry(motion, sm, up: str = "y") -> dict:
    """The skeleton's zero pose (its OFFSETs, what a tool shows before any frame), in
    the terms retargeting tools care about: legs from vertical, arms from level
    (degrees, positive below), the root's and the hips' height and the lowest point
    (joints and End Sites) above the floor y = 0, in the file's units, Y up (``up``)."""
    sk = motion.skeleton
    P0 = zero_pose(sk) @ TO_Y_UP[up].T
    ends = [P0[j] + TO_Y_UP[up] @ e for j, e in enumerate(sk.end_sites) if e is not None]
    pts = np.concatenate([P0, np.array(ends).reshape(-1, 3)])
    out: dict = {"legs_from_vertical_deg": [], "arms_below_level_deg": []}
    for side in ("left", "right"):
        t, f = sm.joint(f"{side}_thigh"), sm.joint(f"{side}_foot")
        out["legs_from_vertical_deg"].append(
            round(float(angle(P0[f] - P0[t], np.array([0.0, -1.0, 0.0]))), 2)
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
