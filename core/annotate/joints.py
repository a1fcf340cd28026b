"""Joints as the user names them: a landmark for its joint, a label for a joint."""

from __future__ import annotations

from core.body.names import joint_name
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
    """A joint as a user names it (:func:`core.body.names.joint_name`: ``lradius`` ->
    ``left elbow``)."""
    return joint_name(ch, name)


def below(ch: Character, j: int, ancestor: int) -> bool:
    """Whether joint ``j`` is a descendant of ``ancestor`` (not itself)."""
    j = ch.joints[j].parent
    while j >= 0:
        if j == ancestor:
            return True
        j = ch.joints[j].parent
    return False
