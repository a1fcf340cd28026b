"""What a foreign skeleton's motion says about its body, from joint positions alone:
whether it is a human at all, whether its left and right are named right, and the
axis each elbow and knee flexes about.

Names say which joint is which part; they can be wrong. Anatomy cannot: knees bend
one way (the flexion axis, thigh x shin, points to the body's left on both legs), feet
point forward, and a human's spine stands over its legs while a quadruped's lies level
over four legs. The hinge axes are what calibration needs and no rest pose shows: a
straight arm in a T-pose looks the same whichever way its elbow bends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.retarget.common import angle, unit

#: A knee or elbow bent at least this much (degrees) shows its flexion axis.
BENT_DEG = 15.0
#: Frames bent that far needed before a flexion axis is trusted.
MIN_BENT_FRAMES = 5
#: Frames in which a skeleton stands like a quadruped (spine level, at 60 to 130
#: degrees from its legs, arms within 35 degrees of its legs) before it is refused;
#: half of them when its zero pose stands that way too.
QUADRUPED_FRACTION = 0.8


@dataclass(frozen=True)
class Hinge:
    """A source hinge (elbow or knee) as its motion shows it.

    ``axis``: the flexion axis (upper x lower bone, so it points the way the
    character's positive hinge axis does) in the local frame of ``frame_joint``, or
    None when too few frames bend it; ``bent_frames``; ``spread_deg``: the 90th
    percentile angle between a bent frame's axis and the mean (0 for a true hinge)."""

    axis: np.ndarray | None
    bent_frames: int
    spread_deg: float | None


def flexion_axis(P: np.ndarray, W: np.ndarray, a: int, b: int, c: int, frame_joint: int) -> Hinge:
    """The flexion axis of the hinge at ``b`` (between bones a->b and b->c), in the local
    frame of ``frame_joint``, from world positions P (F, J, 3) and rotations W."""
    u = unit(P[:, b] - P[:, a])
    v = unit(P[:, c] - P[:, b])
    cross = np.cross(u, v)  # sin(bend) along the axis
    local = np.einsum("fji,fj->fi", W[:, frame_joint], cross)
    s = np.linalg.norm(cross, axis=1)
    bent = s >= np.sin(np.deg2rad(BENT_DEG))
    total = local[bent].sum(axis=0)
    n = int(bent.sum())
    if n < MIN_BENT_FRAMES or np.linalg.norm(total) < 0.5 * s[bent].sum():
        return Hinge(None, n, None)
    axis = total / np.linalg.norm(total)
    spread = angle(local[bent], axis[None])
    return Hinge(axis, n, round(float(np.percentile(spread, 90)), 1))


def _sided(sm, part: str) -> tuple[int | None, int | None]:
    return sm.joint(f"left_{part}"), sm.joint(f"right_{part}")


def side_evidence(P: np.ndarray, sm, toes: dict[str, np.ndarray | None]) -> tuple[float, float]:
    """How the named sides agree with the body's own left (score in [-1, 1]: 1 named
    right, -1 swapped) and how much evidence there was (bent knees and feet pointing,
    in frames' worth).

    ``toes``: per side, the (F, 3) positions a foot points to (its toe joint, End Site
    or child), or None. The body's left is where both knees' flexion axes point and
    (up x the feet's forward direction); the named left is the left thigh minus the
    right one."""
    lt, rt = _sided(sm, "thigh")
    named_left = unit(P[:, lt] - P[:, rt])
    score = weight = 0.0
    for side in ("left", "right"):
        t, k, f = sm.joint(f"{side}_thigh"), sm.joint(f"{side}_shin"), sm.joint(f"{side}_foot")
        c = np.cross(unit(P[:, k] - P[:, t]), unit(P[:, f] - P[:, k]))
        s = np.linalg.norm(c, axis=1)
        bent = s >= np.sin(np.deg2rad(BENT_DEG))
        score += float(np.sum(np.einsum("fi,fi->f", c[bent], named_left[bent])))
        weight += float(s[bent].sum())
    head, hips = sm.joint("head"), sm.joint("hips")
    up = unit(P[:, head] - P[:, hips])
    for side in ("left", "right"):
        toe = toes.get(side)
        if toe is None:
            continue
        fwd = toe - P[:, sm.joint(f"{side}_foot")]
        fwd = fwd - np.sum(fwd * up, axis=1, keepdims=True) * up
        n = np.linalg.norm(fwd, axis=1)
        ok = n > 1e-9
        left = np.cross(up[ok], fwd[ok] / n[ok, None])
        score += float(np.sum(np.einsum("fi,fi->f", left, named_left[ok])))
        weight += float(ok.sum())
    return (score / weight if weight > 0 else 0.0), weight


def quadruped_problem(P: np.ndarray, P0: np.ndarray, sm) -> str | None:
    """Why a skeleton is no human (in words), or None.

    A frame stands like a quadruped when its spine (hips to the first neck joint or the
    head) is 60 to 130 degrees from its legs (hips to feet) and its arms (upper arm to
    hand) within 35 degrees of its legs: four limbs standing under a level spine. A
    human bending over does for a while; a quadruped does nearly throughout."""

    def like(Q: np.ndarray) -> np.ndarray:
        hips = Q[:, sm.joint("hips")]
        neck = sm.roles.get("neck")
        top = Q[:, neck[0]] if neck else Q[:, sm.joint("head")]
        legs = 0.5 * (Q[:, sm.joint("left_foot")] + Q[:, sm.joint("right_foot")]) - hips
        arm_ends = []
        for side in ("left", "right"):
            end = sm.joint(f"{side}_hand") or sm.joint(f"{side}_forearm")
            arm_ends.append(Q[:, end] - Q[:, sm.joint(f"{side}_upperarm")])
        arms = 0.5 * (unit(arm_ends[0]) + unit(arm_ends[1]))
        spine_legs = angle(top - hips, legs)
        return (spine_legs >= 60.0) & (spine_legs <= 130.0) & (angle(arms, legs) <= 35.0)

    frac = float(np.mean(like(P))) if len(P) else 0.0
    zero = bool(like(P0[None])[0])
    if frac >= QUADRUPED_FRACTION or (zero and frac >= QUADRUPED_FRACTION / 2):
        return (
            f"not a human skeleton: its spine lies level over its legs and its arms stand "
            f"like legs in {100 * frac:.0f}% of the frames{' and in its zero pose' if zero else ''} "
            "(a quadruped?); posetrace retargets human figures only"
        )
    return None
