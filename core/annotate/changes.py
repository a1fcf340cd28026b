"""What a :class:`~core.annotate.posing.Posing` announces on its ``changed`` signal.

Every event the model emits is one member here, each said once with what a view
redraws for it. A ``StrEnum``: a member equals its string (``Change.POSE == "pose"``),
so a listener written against the old plain strings keeps working while the names
are checked where they are written.
"""

from __future__ import annotations

from enum import StrEnum


class Change(StrEnum):
    """One kind of change of a photo's editing model (``Posing.changed.emit(kind)``)."""

    #: the constraint set: a constraint added, removed or changed, an edit ended
    #: (the constraints table, the overlay)
    CONSTRAINTS = "constraints"
    #: the pose on screen (``Posing.x``): a solve, an undo, another alternative
    POSE = "pose"
    #: a drag's target moved (emitted before the move's solve, which emits POSE)
    DRAG = "drag"
    #: the photo's camera (a focal length, another constraint set with its cameras)
    CAMERA = "camera"
    #: the photo's proportions (a preset, Fit proportions, fitted ones a solve brought)
    PROPORTIONS = "proportions"
    #: the alternative poses (``Posing.hypotheses``) or which of them is shown
    HYPOTHESES = "hypotheses"
    #: the undo history (what Undo and Redo would do)
    HISTORY = "history"
    #: the joint selected for turning (``Posing.selected``)
    SELECTION = "selection"
