"""The solves of a drag run in a separate process, so the GUI thread only draws.

A warm solve per mouse move (8 LM iterations, 8-13 ms with 14 clicks) was most of the
GUI thread's time per move (``posetrace bench drag --window``).  A thread would not
help: the solver is Python and numba code that holds the GIL (see
:mod:`app.workers.search_worker`).  So a drag's moves are solved in a second solver process,
on the other core: a move only moves the target; at most one solve is in flight, and
the moves made meanwhile are folded into the next one, asked from the pose the last
answer put on screen (:meth:`core.annotate.posing.Posing.drag_request` and
:meth:`~core.annotate.posing.Posing.offer_drag`).  The pose then follows the mouse one solve
behind, and the window draws at its own rate whatever the solver costs.

The process starts on the first drag; until it has said it is ready (1-3 s), and
if it fails, the moves are solved on the GUI thread as before.  The release solves in
full on the GUI thread (:meth:`~core.annotate.posing.Posing.end_drag`): what the user lets go
of is the solver's final answer, not the last move's.
"""

from __future__ import annotations

import time
from typing import Any

from PySide6.QtCore import QObject, Signal

from app.workers.search_worker import SearchError, SearchWorker
from core.errors import ConstraintError


class DragSolver(QObject):
    """``move(posing, pixel)`` for each mouse move of a drag; the answers land on the
    posing (its ``changed`` says ``Change.POSE``).  ``failed(message)``: a move could not be
    solved (the window says why)."""

    failed = Signal(str)

    def __init__(self, ch: Any, prior: Any, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.process = SearchWorker(ch, prior, self)
        self.process.done.connect(self._done)
        self._posing: Any = None
        self._waiting = False  # a move came while a solve was in flight
        self._sent_at = 0.0
        #: in the process (True) or on the GUI thread (False, the old way; tests)
        self.enabled = True
        # counted for ``posetrace bench drag --window``
        self.sent = 0
        self.taken = 0
        self.answer_ms: list[float] = []  # from a request to its answer on screen

    def start(self) -> None:
        """Start the process now (else on the first drag)."""
        self.process.start()

    @property
    def ready(self) -> bool:
        return self.process.is_ready

    def shutdown(self) -> None:
        self._posing = None
        self.process.shutdown()

    def move(self, posing: Any, pixel: Any) -> None:
        """One mouse move: the target moves now, the pose when its solve comes back."""
        if not self.enabled:
            posing.drag_to(pixel)
            return
        if not self.process.pending():  # a no-op once it runs; one that dies while
            self.process.start()  # busy is restarted by the worker, its move retried
        if not self.process.is_ready:  # starting (1-3 s): this move solved here
            posing.drag_to(pixel)
            return
        posing.drag_to(pixel, solve=False)
        self._posing = posing
        if self.process.pending():
            self._waiting = True
        else:
            self._send()

    def _send(self) -> None:
        self._waiting = False
        request = self._posing.drag_request() if self._posing is not None else None
        if request is None:
            return
        self._sent_at = time.perf_counter()
        self.sent += 1
        self.process.submit("drag", request)

    def _done(self, tag: Any, request: Any, out: Any) -> None:
        posing = self._posing
        if posing is None:
            return
        if isinstance(out, SearchError):  # the solver refused or the process died:
            if posing.dragging is not None:  # this move on the GUI thread says why
                try:
                    posing.solve_move()
                except ConstraintError as exc:
                    self.failed.emit(str(exc))
        elif posing.offer_drag(request, out):
            self.taken += 1
            self.answer_ms.append(1e3 * (time.perf_counter() - self._sent_at))
        if self._waiting and posing.dragging is not None:
            self._send()
