"""Joints as the user names them: a landmark for its joint, a label for a joint."""

from __future__ import annotations

from core.body.skeleton import LANDMARKS, Character
from core.errors import ConstraintError


def joint_of(ch: Character, name: str) -> str:
    """The joint a name means: a CMU joint, or the joint of a landmark's bone
    (``left_elbow`` -> ``lradius``, ``head`` -> ``head``)."""
    if name in ch.index:
        return name
    if name in LANDMARKS:
        return LANDMARKS[name][0]
    raise ConstraintError(f"unknown joint or body point {name!r}")


def joint_label(ch: Character, name: str) -> str:
    """A joint as a user names it: the landmark at it (``lradius`` -> ``left elbow``)."""
    for lm, (joint, where) in LANDMARKS.items():
        if joint == name and where in ("joint", "mid"):
            return lm.replace("_", " ")
    side = {"l": "left ", "r": "right "}.get(name[:1], "")
    rest = (
        {
            "hipjoint": "pelvis side",  # the bone from the pelvis's centre to the hip
            "toes": "toes",
            "clavicle": "collarbone",
            "wrist": "forearm twist",  # CMU's wrist bone turns the forearm about its axis
            "thumb": "thumb",
        }.get(name[1:])
        if side
        else None
    )
    if rest is not None:
        return side + rest
    return {"lowerback": "lower back", "upperback": "upper back"}.get(name, name)


def below(ch: Character, j: int, ancestor: int) -> bool:
    """Whether joint ``j`` is a descendant of ``ancestor`` (not itself)."""
    j = ch.joints[j].parent
    while j >= 0:
        if j == ancestor:
            return True
        j = ch.joints[j].parent
    return False
