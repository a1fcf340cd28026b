"""Body points, joints and bones in words: one name for each, the same everywhere.

The constraint list, the solver panel, the status bar, the undo history, the photo's
hover labels and the 3D view's selection all name a body point with
:func:`point_name` (a joint with :func:`joint_name`, a bone with :func:`bone_name`, a
detector's keypoint with :func:`keypoint_name`). A name says what a person would: the
landmark (``"left wrist"``), else the word for the joint (``"left collarbone"``), else
``"near left wrist"`` for a point off every landmark, the nearest one *on the standard
figure*: a name does not move when the photo's proportions change (on a chibi's short
forearm a detector's elbow lies nearest its hand, so its name changed with the preset,
and two points read "near left hand").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.proportions import standard_of
from core.body.skeleton import LANDMARKS, BodyPoint, Character
from core.errors import PosetraceError

#: Words for the CMU joints no landmark is at (by the name without its side's letter).
JOINT_WORDS = {
    "lowerback": "lower back",
    "upperback": "upper back",
    "hipjoint": "pelvis side",  # the bone from the pelvis's centre to the hip
    "clavicle": "collarbone",
    "wrist": "forearm twist",  # CMU's wrist bone turns the forearm about its axis
    "thumb": "thumb",
    "toes": "toes",
    "fingers": "fingers",
}

#: The bone between two landmarks, as a person names it.
BONES = {
    ("shoulder", "elbow"): "upper arm",
    ("elbow", "wrist"): "forearm",
    ("wrist", "hand"): "hand",
    ("hip", "knee"): "thigh",
    ("hip joint", "knee"): "thigh",
    ("knee", "ankle"): "shin",
    ("ankle", "toe"): "foot",
    ("pelvis", "chest"): "lower spine",
    ("chest", "neck base"): "upper spine",
    ("neck base", "neck"): "neck",
    ("neck", "head"): "head",
    ("head", "head top"): "head",
    ("left shoulder", "right shoulder"): "shoulders",
    ("left hip", "right hip"): "hips",
    ("left hip", "left shoulder"): "left side",
    ("right hip", "right shoulder"): "right side",
}

#: Detector keypoints (COCO, OpenPose, BlazePose) that are no landmark, in words.
KEYPOINT_WORDS = {
    "nose": "nose",
    "neck": "neck",
    "mid_hip": "mid hip",
    "left_foot_index": "left toe",
    "right_foot_index": "right toe",
    "left_big_toe": "left toe",
    "right_big_toe": "right toe",
}


def words(name: str) -> str:
    """A code name in words: ``left_wrist`` -> ``left wrist``."""
    return name.replace("_", " ")


def joint_name(ch: Character, joint: str) -> str:
    """A CMU joint as a user names it: the landmark at it (``lradius`` -> ``left
    elbow``, the head's middle for ``head``), else :data:`JOINT_WORDS` with its side
    (``lclavicle`` -> ``left collarbone``)."""
    for lm, (j, where) in LANDMARKS.items():
        if j == joint and where in ("joint", "mid"):
            return words(lm)
    side = {"l": "left ", "r": "right "}.get(joint[:1], "")
    if side and joint[1:] in JOINT_WORDS:
        return side + JOINT_WORDS[joint[1:]]
    return JOINT_WORDS.get(joint, joint)


def keypoint_name(name: str) -> str:
    """A detector's keypoint in words: the landmark of that name, else
    :data:`KEYPOINT_WORDS` (``left_foot_index`` -> ``left toe``)."""
    if name in LANDMARKS:
        return words(name)
    return KEYPOINT_WORDS.get(name, words(name))


def point_name(ch: Character, point: Any) -> str:
    """A body point as a person says it: the landmark's name for a landmark, for the
    CMU joint it is at (``"ltibia"`` -> ``"left knee"``) and for a bone's point there;
    the joint's word for a joint no landmark is at; ``"near left wrist"`` for a point
    off every landmark. Measured on the standard figure whatever ``ch``'s proportions
    (see the module docstring)."""
    if isinstance(point, str) and point in LANDMARKS:
        return words(point)
    std = standard_of(ch)
    bp = _resolved(std, point)
    if bp is None:
        return str(point)
    name, d = _nearest(std, bp)
    if d < 1e-4:
        return words(name)
    if np.allclose(bp.offset, 0):
        return joint_name(std, std.joints[bp.joint].name)
    return f"near {words(name)}"


def bone_name(ch: Character, a: Any, b: Any) -> str:
    """The bone from body point ``a`` to ``b``: ``"left forearm"``; for points off the
    landmarks, by the landmarks nearest them."""
    return bone_words(*(_landmark_words(ch, p) for p in (a, b)))


def bone_words(na: str, nb: str) -> str:
    """The bone between two points named ``na`` and ``nb``: its word (:data:`BONES`),
    with its side; else ``"left hip – left toe"``."""
    word = BONES.get((na, nb))
    if word:
        return word
    side = ""
    for s in ("left ", "right "):
        if na.startswith(s) and nb.startswith(s):
            side, na, nb = s, na[len(s) :], nb[len(s) :]
    word = BONES.get((na, nb))
    return f"{side}{word}" if word else f"{side}{na} – {nb}"


def _landmark_words(ch: Character, p: Any) -> str:
    name = point_name(ch, p)
    return name[len("near ") :] if name.startswith("near ") else name


def _resolved(ch: Character, point: Any) -> BodyPoint | None:
    """``point`` on ``ch``: a name, ``{"joint", "offset"}``, ``(joint, offset)`` or a
    :class:`BodyPoint`; None when it names nothing there."""
    try:
        if isinstance(point, dict):
            return ch.body_point(
                (point["joint"], np.asarray(point.get("offset", (0, 0, 0)), float))
            )
        return ch.body_point(point)
    except (KeyError, TypeError, ValueError, PosetraceError):
        return None


_REST: list[tuple[Character, list[str], np.ndarray]] = []


def _nearest(ch: Character, bp: BodyPoint) -> tuple[str, float]:
    """The landmark nearest ``bp`` in ``ch``'s rest pose, and how far (metres)."""
    cached = next(((n, q) for c, n, q in _REST if c is ch), None)
    if cached is None:
        n = list(LANDMARKS)
        cached = (n, K.point_positions(ch, ch.rest_pose(), K.compile_points(ch, n)))
        _REST.append((ch, *cached))
        del _REST[:-4]
    names, places = cached
    here = K.point_positions(ch, ch.rest_pose(), K.compile_points(ch, [bp]))[0]
    d = np.linalg.norm(places - here, axis=1)
    k = int(np.argmin(d))
    return names[k], float(d[k])
