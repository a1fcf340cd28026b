"""The rest pose a foreign BVH is calibrated on: what a T- or A-pose is, where the
rest is (the zero pose, a frame), and which axis is up."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import MocapFormatError
from core.retarget.common import angle, unit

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


def zero_pose(sk) -> np.ndarray:
    """Joint positions (J, 3) of a BVH skeleton with every channel at rest: the OFFSETs
    (what Blender shows as the armature's rest), whatever the position channels say."""
    P = np.zeros((sk.num_joints, 3))
    for j, p in enumerate(sk.parents):
        P[j] = sk.offsets[j] if p < 0 else P[p] + sk.offsets[j]
    return P


def end_point(sk, Pref: np.ndarray, Wref: np.ndarray, j: int) -> list[np.ndarray]:
    """Candidate far ends of joint j's bone at the rest: its End Site and children."""
    out = [Pref[k] for k in sk.children(j)]
    if sk.end_sites[j] is not None:
        out.append(Pref[j] + Wref[j] @ sk.end_sites[j])
    return out


def end_positions(sk, P: np.ndarray, W: np.ndarray, j: int) -> list[np.ndarray]:
    """The far ends of joint j's bone in every frame (F, 3) each, in the order of
    :func:`end_point`: its children, then its End Site."""
    out = [P[:, k] for k in sk.children(j)]
    if sk.end_sites[j] is not None:
        out.append(P[:, j] + W[:, j] @ sk.end_sites[j])
    return out


def rest_measures(K: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """T-/A-pose measures (degrees) of candidate poses; K[role] is (C, 3) positions."""
    mid = 0.5 * (K["left_thigh"] + K["right_thigh"])
    up = unit(K["head"] - mid)
    side = K["left_thigh"] - K["right_thigh"]
    side = unit(side - np.sum(side * up, -1, keepdims=True) * up)
    keys = ("knee_bend", "leg_from_down", "elbow_bend", "arm_from_down", "arm_from_side")
    m: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for s, sign in (("left", 1.0), ("right", -1.0)):
        thigh, shin, foot = K[f"{s}_thigh"], K[f"{s}_shin"], K[f"{s}_foot"]
        m["knee_bend"].append(angle(shin - thigh, foot - shin))
        m["leg_from_down"].append(angle(foot - thigh, -up))
        ua, fa = K[f"{s}_upperarm"], K[f"{s}_forearm"]
        hand = K.get(f"{s}_hand")
        arm = (hand if hand is not None else fa) - ua
        if hand is not None:
            m["elbow_bend"].append(angle(fa - ua, hand - fa))
        m["arm_from_down"].append(angle(arm, -up))
        flat = arm - np.sum(arm * up, -1, keepdims=True) * up
        m["arm_from_side"].append(angle(flat, sign * side))
    return {
        k: np.max(v, axis=0) if k != "arm_from_down" else np.stack(v) for k, v in m.items() if v
    }


def rest_ok(m: dict[str, np.ndarray]) -> np.ndarray:
    ok = np.ones(m["knee_bend"].shape, dtype=bool)
    for k in ("knee_bend", "leg_from_down", "elbow_bend", "arm_from_side"):
        if k in m:
            ok &= m[k] <= REST_LIMITS[k]
    a = m["arm_from_down"]
    ok &= np.all(
        (a >= REST_LIMITS["arm_from_down_min"]) & (a <= REST_LIMITS["arm_from_down_max"]), 0
    )
    return ok


def rest_problem(m: dict[str, np.ndarray], i: int) -> str:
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


@dataclass(frozen=True)
class Rest:
    """Where a foreign BVH is calibrated: a checked T- or A-pose (the zero pose, or
    ``frame``), or none (``derived``: from the offsets and the motion,
    :mod:`core.retarget.foreign`). ``measures``: the calibration pose's (degrees; for a
    derived rest, the zero pose's); ``passed``: whether they are within
    :data:`REST_LIMITS`; ``warnings``: what the user asked for and did not get."""

    frame: int | None
    derived: bool
    desc: str
    measures: dict
    passed: bool
    warnings: tuple[str, ...] = ()


def pick_rest(motion, sm, P: np.ndarray, P0: np.ndarray, rest_frame) -> Rest:
    """The calibration pose, checked, never searched for in the middle of the motion.

    ``rest_frame``: None (the zero pose when it is a T- or A-pose, else frame 0 when it
    is one, else derived), ``"offsets"`` (the zero pose) or a frame number. A pose given
    that is no T- or A-pose is not calibrated on: the rest is derived instead and a
    warning says why (a bent frame taken as the rest put every forearm 12 cm off)."""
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
    cands = np.concatenate([P0[None], P[:1]], axis=0)  # the zero pose, frame 0
    if rest_frame not in (None, "offsets"):
        cands = np.concatenate([P0[None], P[int(rest_frame)][None]], axis=0)
    K = {r: cands[:, j] for r, j in idx.items()}
    m = rest_measures(K)
    ok = rest_ok(m)

    def kind(i: int) -> str:
        return "T-pose" if np.min(m["arm_from_down"][:, i]) >= 65.0 else "A-pose"

    def measures(i: int) -> dict:
        out = {k: round(float(v[i]), 1) for k, v in m.items() if k != "arm_from_down"}
        out["arm_from_down"] = [round(float(a), 1) for a in m["arm_from_down"][:, i]]
        return out

    derived = "derived from the offsets and the motion"
    if rest_frame == "offsets":
        if ok[0]:
            return Rest(
                None, False, f"the skeleton's zero pose ({kind(0)}), as given", measures(0), True
            )
        why = f"the skeleton's zero pose is no T- or A-pose ({rest_problem(m, 0)})"
        return Rest(None, True, f"{derived} ({why})", measures(0), False,
                    (f"--rest-frame offsets: {why}: calibrated from the offsets and the motion instead",))  # fmt: skip
    if rest_frame is not None:
        n = int(rest_frame)
        if ok[1]:
            return Rest(n, False, f"frame {n} ({kind(1)}), as given", measures(1), True)
        why = f"frame {n} is no T- or A-pose ({rest_problem(m, 1)})"
        return Rest(None, True, f"{derived} ({why})", measures(1), False,
                    (f"--rest-frame {n}: {why}: calibrated from the offsets and the motion instead",))  # fmt: skip
    if ok[0]:
        return Rest(None, False, f"the skeleton's zero pose ({kind(0)})", measures(0), True)
    if F and ok[1]:
        return Rest(0, False, f"frame 0 ({kind(1)})", measures(1), True)
    return Rest(
        None,
        True,
        f"{derived} (no T- or A-pose: the zero pose has {rest_problem(m, 0)}"
        + (f"; frame 0 has {rest_problem(m, 1)})" if F else ")"),
        measures(0),
        False,
    )


TO_Y_UP = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # (x, y, z) -> (x, z, -y)
}


def up_axis(P: np.ndarray, sm, P0: np.ndarray, up: str | None = None) -> tuple[str, np.ndarray]:
    """The file's up axis ('y' or 'z') and the rotation to Y up.

    Given, or from the motion: the head above the feet along +Z in most frames (the
    mean of head-minus-feet directions more than half along +Z) is a Z-up file (as
    Blender, 3ds Max and Unreal keep their scenes); when the motion does not say (a
    figure lying or crawling), the zero pose's head-above-hips direction decides;
    otherwise Y up. A Y-up clip whose figure lies with its head along +Z most of the
    time needs ``"up": "y"`` in a joint mapping file."""
    if up is not None:
        if up not in TO_Y_UP:
            raise ValueError(f"up must be 'y' or 'z', not {up!r}")
        return up, TO_Y_UP[up]
    feet = 0.5 * (P[:, sm.joint("left_foot")] + P[:, sm.joint("right_foot")])
    d = np.mean(unit(P[:, sm.joint("head")] - feet), axis=0)
    if max(d[1], d[2]) < 0.5:  # the motion does not say: the zero pose
        d = unit(P0[sm.joint("head")] - P0[sm.joint("hips")])
    return ("z", TO_Y_UP["z"]) if d[2] > 0.5 and d[2] > d[1] else ("y", TO_Y_UP["y"])
