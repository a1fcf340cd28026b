"""Clicks on the photo: the ``point2d`` constraints a user (or a detector) placed, and
whether they pin the figure down."""

from __future__ import annotations

from core.body.skeleton import LANDMARKS
from core.solve.constraints import ConstraintSet, Point2D, Point3D

PHOTO = "photo"

#: Constraint sources that count as clicks: the user's (None), imported keypoints and
#: the detector's points (core.photo.detect).
CLICK_SOURCES = (None, "keypoints", "detect")

#: 2D points (a 3D point counts twice) before the background search runs (see
#: :func:`determined`).
MIN_POINTS_FOR_SEARCH = 4


def landmark_of(c: Point2D) -> str | None:
    """The landmark a click stands for: its point, or for a detector's point on a bone
    offset (core.photo.detect, id ``det-NAME``) the landmark NAME."""
    if isinstance(c.point, str):
        return c.point
    if c.source == "detect" and c.id.startswith("det-"):
        name = c.id[4:].rstrip("'")
        name = {"nose": None, "left_foot_index": "left_toe", "right_foot_index": "right_toe"}.get(
            name, name
        )
        return name if name in LANDMARKS else None
    return None


#: The machine-made points (a detector's, imported keypoints) that are no landmark but
#: stand for one, by their keypoint's name: a user's click on that landmark replaces
#: them (the nose and the head pulled 11 px apart otherwise), as Detect and Import skip
#: them beside a user's click (core.photo.detect.apply_to_set).
STANDS_FOR = {"nose": "head", "neck": "neck"}

#: The id prefixes of the machine-made points, by their source.
MACHINE_IDS = {"detect": "det-", "keypoints": "kp-"}


def keypoint_of(c: Point2D) -> str | None:
    """The detector's or the importer's name of the keypoint a machine-made point is
    (``det-left_wrist`` -> ``left_wrist``, ``kp-nose`` -> ``nose``), or None."""
    prefix = MACHINE_IDS.get(c.source or "")
    if prefix is None or not c.id.startswith(prefix):
        return None
    return c.id[len(prefix) :].rstrip("'")


def stands_for(c: Point2D) -> str | None:
    """The landmark a click is, or stands for: :func:`landmark_of`, else the landmark
    of :data:`STANDS_FOR` (a detector's nose is the user's head)."""
    name = landmark_of(c)
    if name is not None:
        return name
    return STANDS_FOR.get(keypoint_of(c) or "")


def rivals(cset: ConstraintSet, landmark: str, keep: str | None = None) -> list[str]:
    """The machine-made clicks that stand for ``landmark`` (:func:`stands_for`), but for
    ``keep``: what a user's click on it replaces."""
    return [
        c.id
        for c in cset
        if isinstance(c, Point2D)
        and c.source in MACHINE_IDS
        and c.id != keep
        and c.camera == PHOTO
        and stands_for(c) == landmark
    ]


def clicks_by_landmark(cset: ConstraintSet) -> dict[str, Point2D]:
    """The photo's clicks by landmark: the user's and imported detector keypoints (not
    those a sketch derived), enabled or not. Dragging one moves it, whichever made it."""
    return {
        landmark_of(c): c
        for c in cset
        if isinstance(c, Point2D)
        and c.source in CLICK_SOURCES
        and landmark_of(c) is not None
        and c.camera == PHOTO
    }


def clicks(cset: ConstraintSet) -> list[Point2D]:
    """Every enabled click on the photo (user's and keypoints, any body point)."""
    return [
        c
        for c in cset.enabled()
        if isinstance(c, Point2D) and c.source in CLICK_SOURCES and c.camera == PHOTO
    ]


def determined(cset: ConstraintSet) -> bool:
    """Whether a constraint set pins a figure down: at least
    :data:`MIN_POINTS_FOR_SEARCH` 2D points (a 3D point or pin counts twice).  The rule
    for searching from the prior's means and for calling a photo "posed"
    (:func:`solved_status`)."""
    cons = cset.enabled()
    n2d = sum(1 for c in cons if isinstance(c, Point2D))
    n3d = sum(1 for c in cons if isinstance(c, Point3D))  # fixed pins included
    return n2d + 2 * n3d >= MIN_POINTS_FOR_SEARCH


def solved_status(cset: ConstraintSet) -> str:
    """The session status a photo solved on ``cset`` earns: ``"posed"`` when the
    constraints pin the figure down (:func:`determined`), else ``"todo"`` (a pose from
    one or two clicks is a start, not an answer). The window and ``posetrace session
    solve`` both ask it."""
    return "posed" if determined(cset) else "todo"
