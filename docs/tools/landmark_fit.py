"""Where annotators click, measured: the crown, the neck and the hips on the character.

The landmarks of :data:`core.body.skeleton.LANDMARKS` that a person clicks on a photo are
meant to be where people and datasets put them, not where a motion-capture skeleton
happens to have a joint. Three of them differ from the CMU joints, and their places
are measured here from real labelled photos (``annotations.json`` of
``../shared/data/photos``: COCO, MPII, AI Challenger, CrowdPose, OCHuman, PoseTrack,
JHMDB, MHP; 2D labels of 56 people) as ratios of 2D distances that do not depend on
the photo's scale, then placed on the character so that its frontal view has the same
ratios:

* ``crown``: (head top - shoulders' midpoint) / torso, over people whose torso is
  within 20 degrees of upright in the image (torso: shoulders' midpoint to hips'
  midpoint). On the character the crown lies on the head bone's line, above its end.
* ``neck``: (upper neck - shoulders' midpoint) / (head top - shoulders' midpoint) over
  the MPII-style upper-neck labels (MPII, MHP).
* ``hips``: hip width / shoulder width over near-frontal upright people (shoulder width
  > 0.55 torso), and thigh / torso over upright people with a straight leg (knee angle
  > 160 degrees in the image): how much wider and higher than the mocap hip centres
  annotators put the hips.

Medians (robust to the few odd labels); each ratio comes with its count and the
standard error of the median (1.2533 sd / sqrt(n)). The character's frontal view is
its rest pose (spine upright, legs in the frontal plane) seen from the front,
orthographically. :func:`fit` returns the offsets that :data:`core.body.skeleton.LANDMARKS`
holds (in units of the bone's length, so they scale with the bone);
``python -m docs.tools.landmark_fit ANNOTATIONS.json`` prints the measurement.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from core.body.skeleton import Character

#: Torso tilt in the image (degrees) up to which a person counts as upright.
UPRIGHT_DEG = 20.0
#: Shoulder width / torso above which a person counts as facing the camera.
FRONTAL = 0.55
#: Knee angle (degrees) above which a leg counts as straight.
STRAIGHT_DEG = 160.0
UPPER_NECK = ("upper_neck",)  # MPII / MHP: the neck just under the chin


def _pt(rec: dict, name: str) -> np.ndarray | None:
    j = rec.get("joints", {}).get(name)
    return None if j is None else np.asarray(j[:2], dtype=float)


def _angle(a, b, c) -> float:
    u, v = a - b, c - b
    cos = u @ v / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-12)
    return math.degrees(math.acos(float(np.clip(cos, -1.0, 1.0))))


def _summary(v: list[float]) -> dict:
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"n": 0}
    se = 1.2533 * float(a.std(ddof=1)) / math.sqrt(a.size) if a.size > 1 else float("nan")
    return {"median": round(float(np.median(a)), 4), "se": round(se, 4), "n": int(a.size)}


def annotation_ratios(records: Sequence[dict]) -> dict:
    """The scale-free 2D ratios of the module doc, over the labelled people: median,
    its standard error and count of each."""
    return {k: _summary(v) for k, v in ratio_values(records).items()}


def ratio_values(records: Sequence[dict]) -> dict[str, list[float]]:
    """Every labelled person's value of each ratio of :func:`annotation_ratios`."""
    crown, neck, width, thigh = [], [], [], []
    for r in records:
        ls, rs = _pt(r, "left_shoulder"), _pt(r, "right_shoulder")
        lh, rh = _pt(r, "left_hip"), _pt(r, "right_hip")
        ht = _pt(r, "head_top")
        if ls is None or rs is None:
            continue
        msh = 0.5 * (ls + rs)
        sw = float(np.linalg.norm(ls - rs))
        if ht is not None:
            for n in UPPER_NECK:
                un = _pt(r, n)
                if un is not None and np.linalg.norm(ht - msh) > 0:
                    neck.append(float(np.linalg.norm(un - msh) / np.linalg.norm(ht - msh)))
        if lh is None or rh is None:
            continue
        mh = 0.5 * (lh + rh)
        torso = float(np.linalg.norm(msh - mh))
        if torso <= 0:
            continue
        d = mh - msh
        tilt = math.degrees(math.atan2(abs(d[0]), d[1]))  # 0: hips straight below
        if tilt > UPRIGHT_DEG:
            continue
        if ht is not None:
            crown.append(float(np.linalg.norm(ht - msh)) / torso)
        if sw / torso > FRONTAL:
            width.append(float(np.linalg.norm(lh - rh)) / sw)
        legs = []
        for s, h in (("left", lh), ("right", rh)):
            k, a = _pt(r, f"{s}_knee"), _pt(r, f"{s}_ankle")
            if k is not None and a is not None and _angle(h, k, a) > STRAIGHT_DEG:
                legs.append(float(np.linalg.norm(h - k)) / torso)
        if legs:
            thigh.append(float(np.mean(legs)))
    return {
        "crown_over_torso": crown,
        "upper_neck_over_crown": neck,
        "hip_width_over_shoulder_width": width,
        "thigh_over_torso": thigh,
    }


def _frontal(ch: Character) -> dict[str, np.ndarray]:
    from core.body import kinematics as K

    P = K.joint_positions(ch, ch.rest_pose())
    return {n: P[ch.joint_index(n)] for n in ch.names}


def fit(ch: Character, ratios: dict) -> dict:
    """Landmark places on ``ch`` that reproduce the measured ratios in its frontal view:
    ``{"crown_along_head": k}`` (crown = head joint + k x head bone), ``{"hip_out_m",
    "hip_up_m"}`` (annotator hip = mocap hip centre + that much outwards and up), and
    the upper neck's height above the ``upperneck`` joint (m), for the table."""
    P = _frontal(ch)
    xy = {n: p[:2] for n, p in P.items()}
    msh = 0.5 * (xy["lhumerus"] + xy["rhumerus"])
    sw = float(np.linalg.norm(xy["lhumerus"] - xy["rhumerus"]))
    hips = {s: xy[f"{s}femur"] for s in "lr"}
    knees = {s: xy[f"{s}tibia"] for s in "lr"}
    # hips: outwards so the width ratio matches, then up so thigh / torso matches
    w_mocap = float(np.linalg.norm(hips["l"] - hips["r"]))
    out = 0.5 * (ratios["hip_width_over_shoulder_width"]["median"] * sw - w_mocap)

    def hip_at(up: float) -> dict:
        return {
            s: hips[s] + np.array([(out if s == "l" else -out), up])
            for s in "lr"  # the character's left is +x
        }

    def thigh_ratio(up: float) -> float:
        h = hip_at(up)
        torso = float(np.linalg.norm(msh - 0.5 * (h["l"] + h["r"])))
        th = np.mean([np.linalg.norm(h[s] - knees[s]) for s in "lr"])
        return float(th / torso)

    from scipy.optimize import brentq

    target = ratios["thigh_over_torso"]["median"]
    up = float(brentq(lambda u: thigh_ratio(u) - target, -0.15, 0.15))
    h = hip_at(up)
    torso = float(np.linalg.norm(msh - 0.5 * (h["l"] + h["r"])))
    crown_y = msh[1] + ratios["crown_over_torso"]["median"] * torso
    jh = ch.joint_index("head")
    bone = ch.joints[jh].bone
    k = float((crown_y - P["head"][1]) / bone[1])
    neck_y = msh[1] + ratios["upper_neck_over_crown"]["median"] * (crown_y - msh[1])
    return {
        "crown_along_head": round(k, 3),
        "crown_above_head_end_m": round(float((k - 1.0) * np.linalg.norm(bone)), 4),
        "crown_above_shoulders_m": round(float(crown_y - msh[1]), 4),
        "hip_out_m": round(float(out), 4),
        "hip_up_m": round(up, 4),
        "upper_neck_above_upperneck_joint_m": round(float(neck_y - P["upperneck"][1]), 4),
        "frontal_torso_m": round(torso, 4),
        "frontal_shoulder_width_m": round(sw, 4),
    }


def measure(path: str | Path, ch: Character | None = None) -> dict:
    """Ratios from an annotations file and the landmark places they give on ``ch``."""
    from core.body.skeleton import default_character

    records = json.loads(Path(path).read_text())
    ratios = annotation_ratios(records)
    return {"ratios": ratios, "character": fit(ch or default_character(), ratios)}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m docs.tools.landmark_fit ANNOTATIONS.json", file=sys.stderr)
        return 2
    print(json.dumps(measure(args[0]), indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
