"""Undo and redo for a photo's editing model: labelled snapshots on two stacks.

One implementation for every step :class:`~core.annotate.posing.Posing` records (an
edit, a whole drag, a pick among the alternatives, a pose reset): a step is the state
*before* it and a label ("drag left_wrist"); undoing it puts the state of now on the
redo stack under the same label.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from core.annotate.anchor import Anchor

#: Steps kept: the oldest go first.
UNDO_LIMIT = 200

T = TypeVar("T")


@dataclass(frozen=True)
class Snapshot:
    """What undo restores of one photo: the constraint set as JSON, the pose, and the
    consensus's anchor that was on it (:class:`core.annotate.anchor.Anchor`)."""

    constraints: dict
    x: np.ndarray
    anchor: Anchor | None = None


class UndoStack(Generic[T]):
    """Labelled states to go back (undo) and forth (redo) to; a new step clears redo."""

    def __init__(self, limit: int = UNDO_LIMIT) -> None:
        self.limit = int(limit)
        self._undo: list[tuple[str, T]] = []
        self._redo: list[tuple[str, T]] = []

    def __len__(self) -> int:
        """The steps that can be undone."""
        return len(self._undo)

    def push(self, label: str, before: T, *, merge: bool = False) -> None:
        """A new step, from state ``before``; ``merge``: it continues the last step (a
        run of turns of one joint is one step), which keeps its own earlier state."""
        if not (merge and self._undo):
            self._undo.append((label, before))
            del self._undo[: -self.limit]
        self._redo.clear()

    def can_undo(self) -> bool:
        return bool(self._undo)

    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo_label(self) -> str:
        """The label of the step Undo takes back ("" when none)."""
        return self._undo[-1][0] if self._undo else ""

    def redo_label(self) -> str:
        """The label of the step Redo brings back ("" when none)."""
        return self._redo[-1][0] if self._redo else ""

    def undo(self, now: T) -> T | None:
        """The state before the last step (None: nothing to undo); ``now`` is kept for
        Redo."""
        return _move(self._undo, self._redo, now)

    def redo(self, now: T) -> T | None:
        """The state after the last undone step (None: nothing to redo); ``now`` is kept
        for Undo."""
        return _move(self._redo, self._undo, now)


def _move(source: list[tuple[str, T]], dest: list[tuple[str, T]], now: T) -> T | None:
    if not source:
        return None
    label, state = source.pop()
    dest.append((label, now))
    return state
