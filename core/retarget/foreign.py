"""BVH of any skeleton onto the character: joints by name, world rotations calibrated
on a rest pose (docs/mocap.md, "How a foreign skeleton is read")."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.retarget.anatomy import MIN_BENT_FRAMES, flexion_axis, quadruped_problem, side_evidence
from core.retarget.common import (
    angle,
    project_world_rotations,
    slerp_world,
    standard_tpose,
    swing,
    unit,
)
from core.retarget.rest import (
    TO_Y_UP,
    end_point,
    end_positions,
    pick_rest,
    up_axis,
    zero_pose,
)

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
    sides_given: bool = False,
) -> np.ndarray:
    """Character poses (F, 6+D) from a BVH of any skeleton whose joints ``sm`` (a
    :class:`core.retarget.schemes.SkeletonMap`) names; every frame is kept (``info``'s
    ``first_frame`` says whether frame 0 is a calibration frame, not motion).

    First the motion's anatomy (:mod:`core.retarget.anatomy`): a skeleton that stands
    like a quadruped is refused; one whose knees and feet say its "left" limbs are on
    its right is read with the sides swapped, and a warning says so (only warned when a
    mapping file named the sides: ``sides_given``).

    Calibration on a checked rest pose (the zero pose or a frame: :func:`pick_rest`):
    the character's :func:`standard_tpose` is turned as a whole onto the source's rest
    (G, least squares over the directions from the hips to the hip joints, shoulders
    and head), then each bone is swung (the smallest rotation) onto the source bone's
    rest direction, W_cal. Without one (no T- or A-pose in the zero pose or frame 0)
    the rest is derived from the offsets and the motion (:func:`derived_rest`): each
    bone's direction in its joint's frame, and which way its side axis lies there
    (the hips' and shoulders' line, the elbows' and knees' flexion axes). A character
    bone then turns in the world as its source bone turned since the rest:
    W_char(f) = W_src(f) W_src(rest)^T W_cal. The upper arm's and thigh's twist is the
    one that puts the character's elbow and knee axis on the source's flexion axis, as
    the motion shows it (a T-pose does not: a straight arm looks the same whichever way
    its elbow bends); elbows and knees then take the angle that points the forearm and
    shin where the source's point. Spines and necks with another number of bones are
    spread by arc length (:func:`chain_plan`); an upper arm or thigh split into twist
    segments takes the segment next to the elbow or knee. Hands, fingers, toes,
    clavicles and twist bones are not read (the character's are rigid). The root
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
    warnings: list[str] = []
    still = [
        sk.names[j]
        for js in sm.roles.values()
        for j in js
        if not any(c.endswith("rotation") for c in sk.channels[j])
    ]
    if still:
        warnings.append(
            f"{len(still)} of the joints read have no rotation channels ({', '.join(still[:6])}"
            f"{' ...' if len(still) > 6 else ''}): they keep their rest rotations, whatever "
            "their position channels say, so the character does not follow them"
        )
    problem = quadruped_problem(P, P0, sm)
    if problem is not None:
        raise MocapFormatError(problem, motion.source)
    sm, sides = _check_sides(sk, sm, P, W, sides_given, warnings)
    rest = pick_rest(motion, sm, P, P0, rest_frame)
    warnings.extend(rest.warnings)
    ref = rest.frame
    if ref is None:
        Pr, Wr = P0, np.broadcast_to(M, (sk.num_joints, 3, 3))
    else:
        Pr, Wr = P[ref], W[ref]

    xs = standard_tpose(ch)
    fkT = forward(ch, xs)
    pT, WT = fkT.positions, fkT.rotations
    J = ch.joint_index
    role = sm.joint

    drivers: dict[str, tuple] = {"root": ("share", role("hips"), 1, 1)}
    dirs: dict[str, np.ndarray | tuple | None] = {"root": None}
    ends_of: dict[str, list[np.ndarray]] = {}  # a bone without a role joint at its end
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
            ends_of[cname] = [P[:, s] + (P[:, s] - P[:, upper])]
        elif to is not None:
            dirs[cname] = Pr[to] - Pr[s]
            ends_of[cname] = [P[:, to]]
        else:
            ends = end_point(sk, Pr, Wr, s)
            dirs[cname] = ends[0] - Pr[s] if len(ends) == 1 else None
            ends_of[cname] = end_positions(sk, P, W, s) if len(ends) == 1 else []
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
    chords: dict[str, tuple] = {}  # chain bone -> (source chain, fractions, character chord)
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
            chords[cname] = (nodes, src_pos, tc[i0], tc[i1], cpos[i1] - cpos[i0])
    drivers["head"] = ("share", head, 1, 1)
    ends = end_point(sk, Pr, Wr, head)
    prev = torso_nodes[-1] if not neck else neck_nodes[-2]
    neck_dir = Pr[head] - Pr[prev]
    k_best = max(
        range(len(ends)),
        key=lambda k: float(np.dot(unit(ends[k] - Pr[head]), unit(neck_dir))),
        default=None,
    )
    good = k_best is not None and float(np.dot(unit(ends[k_best] - Pr[head]), unit(neck_dir))) > 0.7
    dirs["head"] = ends[k_best] - Pr[head] if good else None
    ends_of["head"] = [end_positions(sk, P, W, head)[k_best]] if good else []

    hinge_src = _hinges(sm, drivers, P, W, ends_of)
    if rest.derived:
        bases = derived_rest(ch, sk, sm, P, W, M, drivers, ends_of, chords, hinge_src, prev)
    else:
        # G: the character's T-pose turned onto the source's rest as a whole: the
        # directions from the hips to the hip joints, shoulders and head (directions, not
        # positions: a figure with other proportions has the same directions)
        pairs = [("lfemur", "left_thigh"), ("rfemur", "right_thigh"), ("lhumerus", "left_upperarm"),
                 ("rhumerus", "right_upperarm"), ("head", "head")]  # fmt: skip
        a = unit(np.array([Pr[role(r)] - Pr[role("hips")] for _c, r in pairs]))
        b = unit(np.array([pT[J(c)] - pT[0] for c, _r in pairs]))
        G = Rotation.align_vectors(a, b)[0].as_matrix()
        bases = {}
        for cname in drivers:
            j = J(cname)
            base = G @ WT[j]
            d = dirs.get(cname)
            if d is not None:  # swing onto the source bone's rest direction
                d_src, d_char = d if isinstance(d, tuple) else (d, WT[j] @ ch.joints[j].bone)
                if np.linalg.norm(d_src) > 1e-9 and np.linalg.norm(d_char) > 1e-9:
                    base = swing(G @ d_char, d_src) @ base
            bases[cname] = base
        _hinge_twists(ch, bases, drivers, hinge_src, Wr)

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
            (s0, w0), *more = drv[1]
            Dj, acc = W[:, s0] @ Wr[s0].T, w0
            for s1, w1 in more:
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
        Wc[:, j] = Dj @ bases[jt.name]
    X = project_world_rotations(ch, Wc, hinges="direction")

    # root path: the source's hip joints, scaled by leg length
    legs_src, legs_char = [], []
    for side, c in (("left", "l"), ("right", "r")):
        t, k, f = role(f"{side}_thigh"), role(f"{side}_shin"), role(f"{side}_foot")
        legs_src.append(_bone_length(sk, Pr, t, k) + _bone_length(sk, Pr, k, f))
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
    # frame 0 calibrated on is a calibration frame a tool put before the motion when the
    # motion does not go on from it (the joints jump): else it is motion, and kept
    first = 1 if ref == 0 and F > 1 and _calibration_frame(P, sm, leg_src) else 0
    desc = rest.desc + (", a calibration frame before the motion (dropped)" if first else "")
    if ref == 0 and not first:
        desc += ", part of the motion (kept)"
    if info is not None:
        info.update(sm.report())
        info.update(
            rest=desc,
            rest_frame=ref,
            rest_measures_deg=rest.measures,
            first_frame=first,
            calibration={
                "method": "derived"
                if rest.derived
                else ("frame" if ref is not None else "zero pose"),
                "frame": ref,
                "check": {"passed": rest.passed, "measures_deg": rest.measures},
                "frame_0_dropped": bool(first),
                "sides": sides,
                "hinges": _hinge_report(hinge_src),
            },
            up=up,
            leg_length_file_units=round(leg_src, 4),
            unit=unit_guess(leg_src, leg_char),
            metres_per_file_unit=round(scale, 6),
            warnings=list(warnings),
        )
    return X


#: The character's hinges read from the motion: (limb, character joint whose twist the
#: hinge sets, the hinge joint, its upper and lower role, the role the lower bone ends at).
HINGES: tuple[tuple[str, str, str], ...] = tuple(
    (f"{side}_{h}", f"{c}{upper}", f"{c}{lower}")
    for side, c in (("left", "l"), ("right", "r"))
    for h, upper, lower in (("elbow", "humerus", "radius"), ("knee", "femur", "tibia"))
)


def _hinges(sm, drivers, P, W, ends_of) -> dict[str, dict]:
    """Each elbow's and knee's flexion axis as the motion shows it, in the frames of the
    upper bone's driver, of the lower bone, and (knees) of the foot."""
    out: dict[str, dict] = {}
    for limb, upper, lower in HINGES:
        side = limb.split("_")[0]
        a_role, b_role = ("upperarm", "forearm") if "elbow" in limb else ("thigh", "shin")
        a, b = sm.joint(f"{side}_{a_role}"), sm.joint(f"{side}_{b_role}")
        ends = ends_of.get(lower) or []
        if a is None or b is None or not ends:
            continue
        Q = np.concatenate([P[:, [a, b]], ends[0][:, None]], axis=1)
        Wq = np.concatenate([W[:, [drivers[upper][1], b]], W[:, [b]]], axis=1)
        frames = {
            "upper": flexion_axis(Q, Wq, 0, 1, 2, 0),
            "lower": flexion_axis(Q, Wq, 0, 1, 2, 1),
        }
        foot = sm.joint(f"{side}_foot")
        if "knee" in limb and foot is not None:
            Wf = np.concatenate([Wq[:, :2], W[:, [foot]]], axis=1)
            frames["foot"] = flexion_axis(Q, Wf, 0, 1, 2, 2)
        out[limb] = frames
    return out


def _hinge_twists(ch: Character, bases: dict, drivers: dict, hinges: dict, Wr) -> None:
    """Turn each upper arm's and thigh's calibration about its bone so the character's
    elbow or knee axis lies on the source's flexion axis at the rest (``bases`` in
    place); the angle turned goes into the hinge's report."""
    for limb, upper, lower in HINGES:
        hg = hinges.get(limb, {}).get("upper")
        if hg is None or hg.axis is None:
            continue
        j, jl = ch.joint_index(upper), ch.joint_index(lower)
        jt, lt = ch.joints[j], ch.joints[jl]
        base = bases[upper]
        t = unit(base @ jt.bone)
        h = base @ lt.frame[:, "xyz".index(lt.axes)]
        n = Wr[drivers[upper][1]] @ hg.axis
        h, n = h - np.dot(h, t) * t, n - np.dot(n, t) * t
        if np.linalg.norm(h) < 1e-6 or np.linalg.norm(n) < 1e-6:
            continue
        phi = float(np.arctan2(np.dot(t, np.cross(h, n)), np.dot(h, n)))
        bases[upper] = Rotation.from_rotvec(phi * t).as_matrix() @ base
        hinges[limb]["twist_deg"] = round(float(np.degrees(phi)), 1) + 0.0


def _hinge_report(hinges: dict) -> dict:
    out = {}
    for limb, frames in hinges.items():
        hg = frames["upper"]
        out[limb] = {
            "bent_frames": hg.bent_frames,
            "axis_from_motion": hg.axis is not None,
            "axis_spread_deg": hg.spread_deg,
            **({"twist_deg": frames["twist_deg"]} if "twist_deg" in frames else {}),
        }
    return out


def _bone_length(sk, Pr: np.ndarray, top: int, bottom: int) -> float:
    """Length from joint ``top`` to ``bottom`` along the hierarchy: a bone split into
    twist segments counts whole whatever its segments' rest turns (the straight line
    across a zero pose that bends them is shorter)."""
    path = path_to(sk.parents, bottom, top)
    if path is None:
        return float(np.linalg.norm(Pr[bottom] - Pr[top]))
    return float(sum(np.linalg.norm(Pr[b] - Pr[a]) for a, b in zip(path, path[1:], strict=False)))


def _calibration_frame(P: np.ndarray, sm, leg: float) -> bool:
    """Whether frame 0 stands apart from the motion (a calibration frame a tool put
    before it, Rigify's and CMU's converters do): from frame 0 to 1 the pose (joints
    about the hips) or the hips themselves jump more than 10% of the legs' length and
    six times their median step between the later frames."""
    hips = sm.joint("hips")
    js = [j for js in sm.roles.values() for j in js]
    pose = P[:, js] - P[:, hips : hips + 1]
    steps = (
        np.linalg.norm(np.diff(pose, axis=0), axis=2).max(axis=1),
        np.linalg.norm(np.diff(P[:, hips], axis=0), axis=1),
    )
    for step in steps:
        later = float(np.median(step[1:])) if len(step) > 1 else 0.0
        if step[0] > max(0.1 * leg, 6.0 * later):
            return True
    return False


def _check_sides(sk, sm, P, W, sides_given: bool, warnings: list[str]):
    """The skeleton map with its sides swapped when the anatomy says they are, and a
    word on what was found."""
    from dataclasses import replace

    toes = {}
    for side in ("left", "right"):
        toe = sm.joint(f"{side}_toe")
        foot = sm.joint(f"{side}_foot")
        if toe is not None:
            toes[side] = P[:, toe]
        else:
            e = end_positions(sk, P, W, foot)
            toes[side] = e[0] if len(e) == 1 else None
    score, weight = side_evidence(P, sm, toes)
    if weight < MIN_BENT_FRAMES:
        return sm, "not checked (no bent knees, no toes)"
    if score > -0.5:
        return sm, f"as named (agreement {score:+.2f})"
    named = ", ".join(
        sm.names[sm.joint(f"left_{p}")]
        for p in ("thigh", "upperarm")
        if sm.joint(f"left_{p}") is not None
    )
    why = (
        f"the joints named left ({named}) are on the figure's right, and those named right "
        f"on its left: its knees bend and its feet point that way (agreement {score:+.2f})"
    )
    if sides_given:
        warnings.append(f"{why}; not swapped, as the joint mapping file names the sides")
        return sm, f"swapped in the file, kept as the mapping file names them ({score:+.2f})"
    roles = {}
    for r, js in sm.roles.items():
        if r.startswith("left_"):
            roles["right_" + r[5:]] = js
        elif r.startswith("right_"):
            roles["left_" + r[6:]] = js
        else:
            roles[r] = js
    warnings.append(f"{why}: read with left and right swapped")
    return replace(
        sm, roles=roles
    ), f"swapped in the file: read with left and right exchanged ({score:+.2f})"


def _frame(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The orthonormal frame (columns) whose first axis is p and second lies towards r."""
    p = unit(p)
    r = r - np.dot(r, p) * p
    if np.linalg.norm(r) < 1e-9:
        r = np.cross(p, [1.0, 0.0, 0.0])
        if np.linalg.norm(r) < 1e-6:
            r = np.cross(p, [0.0, 1.0, 0.0])
    r = unit(r)
    return np.column_stack([p, r, np.cross(p, r)])


def _local_mean(W: np.ndarray, s: int, v: np.ndarray) -> np.ndarray:
    """The mean of world directions v (F, 3) in joint s's frame, a unit vector."""
    return unit(np.einsum("fji,fj->i", W[:, s], unit(v)))


def derived_rest(
    ch, sk, sm, P, W, M, drivers, ends_of, chords, hinges, prev
) -> dict[str, np.ndarray]:
    """World rotations the character's driven bones have when the source stands in its
    zero pose, without a T-pose anywhere: each from its source bone's frame, where the
    two directions that fix a bone lie in it (constant in a rigid bone, so any pose
    shows them; means over the frames):

    * its direction: to the joint it points to (an End Site for a leaf; along the
      chain for a spine or neck spread over other joints);
    * its side axis: the elbow's or knee's flexion axis for the arms and legs (feet:
      the knee's), the body's left for the torso, neck and head: the line of the hip
      joints at the hips, of the shoulders at the chest, between them in between.

    The character's counterparts come from its standard T-pose (left along +X, the
    elbows' and knees' hinge axes). The root: the hip joints and the spine's direction
    in the hips' frame, fitted (least squares) to the character's."""
    from core.body.kinematics import forward

    fk = forward(ch, standard_tpose(ch))
    pT, WT = fk.positions, fk.rotations
    J, role = ch.joint_index, sm.joint
    hips_line = P[:, role("left_thigh")] - P[:, role("right_thigh")]
    # the shoulders' line: the upper arms' joints (clavicles may start at one point)
    chest_line = P[:, role("left_upperarm")] - P[:, role("right_upperarm")]
    hips_char = unit(pT[J("lfemur")] - pT[J("rfemur")])
    chest_char = unit(pT[J("lhumerus")] - pT[J("rhumerus")])
    out: dict[str, np.ndarray] = {}

    def ref_joint(cname: str) -> int:
        d = drivers[cname]
        return d[1] if d[0] == "share" else max(d[1], key=lambda sw: sw[1])[0]

    def place(cname: str, R: np.ndarray) -> None:
        out[cname] = M @ R  # the source's frame at its zero pose is M (Y up)

    # the root: hip joints and the spine, least squares
    hips = role("hips")
    top = prev
    a = np.array([
        _local_mean(W, hips, P[:, role("left_thigh")] - P[:, hips]),
        _local_mean(W, hips, P[:, role("right_thigh")] - P[:, hips]),
        _local_mean(W, hips, P[:, top] - P[:, hips]),
    ])  # fmt: skip
    b = unit(np.array([WT[0].T @ (pT[J("lfemur")] - pT[0]), WT[0].T @ (pT[J("rfemur")] - pT[0]),
                       WT[0].T @ (pT[J("lowerneck")] - pT[0])]))  # fmt: skip
    ok = np.linalg.norm(np.array([
        P[:, role("left_thigh")] - P[:, hips], P[:, role("right_thigh")] - P[:, hips]
    ]), axis=2).mean(axis=1) > 1e-6 * (1.0 + np.abs(P).max())  # fmt: skip
    weights = np.array([1.0 if ok[0] else 0.0, 1.0 if ok[1] else 0.0, 0.02])
    if weights[:2].sum() < 2:  # the hips joint on a hip joint: its line and the spine
        a[0] = _local_mean(W, hips, hips_line)
        b[0] = WT[0].T @ hips_char
        weights = np.array([1.0, 0.0, 1.0])
    place("root", Rotation.align_vectors(a, b, weights=weights)[0].as_matrix())

    torso_w = {"lowerback": 0.25, "upperback": 0.5, "thorax": 1.0, "lowerneck": 1.0,
               "upperneck": 1.0, "head": 1.0}  # fmt: skip
    for cname in drivers:
        if cname == "root":
            continue
        j = J(cname)
        jt = ch.joints[j]
        s = ref_joint(cname)
        if cname in chords:  # a spine or neck bone, along its share of the source chain
            nodes, src_pos, t0, t1, chord = chords[cname]
            p_c = WT[j].T @ chord
            p_s = _local_mean(
                W, s, _chain_point(P, nodes, src_pos, t1) - _chain_point(P, nodes, src_pos, t0)
            )
        elif cname in CHAR_LIMBS or cname == "head":
            ends = ends_of.get(cname) or []
            if ends:
                p_c = jt.bone
                p_s = _local_mean(W, s, ends[0] - P[:, _self_joint(sm, cname, s)])
            else:  # no end: the direction it comes from
                p_c = WT[j].T @ (pT[j] - pT[jt.parent])
                p_s = _local_mean(W, s, P[:, s] - P[:, sk.parents[s]])
        else:
            p_c = jt.bone
            p_s = _local_mean(W, s, P[:, s] - P[:, sk.parents[s]])
        r_c = r_s = None
        limb = _limb_of(cname)
        if limb is not None:
            side, hinge, part = limb
            hg = hinges.get(f"{side}_{hinge}", {}).get(part)
            if hg is not None and hg.axis is not None:
                lower = ch.joints[J(f"{cname[0]}{'radius' if hinge == 'elbow' else 'tibia'}")]
                axis = lower.frame[:, "xyz".index(lower.axes)]
                upper_j = lower.parent
                r_c = axis if part != "foot" else WT[j].T @ (WT[upper_j] @ axis)
                r_s = hg.axis
        if r_c is None:
            w = torso_w.get(cname, 1.0 if (limb and limb[1] == "elbow") else 0.0)
            r_c = WT[j].T @ ((1 - w) * hips_char + w * chest_char)
            r_s = _local_mean(W, s, (1 - w) * unit(hips_line) + w * unit(chest_line))
        place(cname, _frame(p_s, r_s) @ _frame(p_c, r_c).T)
    return out


def _limb_of(cname: str) -> tuple[str, str, str] | None:
    """(side, hinge, part) of a limb bone: lradius -> ("left", "elbow", "lower")."""
    parts = {"humerus": ("elbow", "upper"), "radius": ("elbow", "lower"),
             "femur": ("knee", "upper"), "tibia": ("knee", "lower"), "foot": ("knee", "foot")}  # fmt: skip
    if cname[0] in "lr" and cname[1:] in parts:
        return ("left" if cname[0] == "l" else "right", *parts[cname[1:]])
    return None


def _self_joint(sm, cname: str, s: int) -> int:
    """The source joint a limb bone starts at (its role's joint; a twist segment's
    driver starts further down the same bone)."""
    if cname == "head":
        return s
    return sm.joint(CHAR_LIMBS[cname][0])


def _chain_point(P: np.ndarray, nodes: list[int], src_pos: np.ndarray, t: float) -> np.ndarray:
    """Per frame (F, 3), the point at arc fraction t of the source chain ``nodes`` (its
    rest positions ``src_pos`` fix which bone and where on it)."""
    seg = np.linalg.norm(np.diff(src_pos, axis=0), axis=1)
    c = np.concatenate([[0.0], np.cumsum(seg)])
    if c[-1] <= 0:
        return P[:, nodes[0]]
    tt = float(np.clip(t, 0.0, 1.0)) * c[-1]
    k = int(np.clip(np.searchsorted(c, tt, side="right") - 1, 0, len(seg) - 1))
    w = (tt - c[k]) / seg[k] if seg[k] > 0 else 0.0
    return P[:, nodes[k]] + w * (P[:, nodes[k + 1]] - P[:, nodes[k]])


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
