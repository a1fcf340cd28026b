"""When the window's background searches are asked, what each one is for, and which
answers still count: the policy, in plain Python (no Qt here; the queue is the search
process's :class:`app.workers.search_worker.SearchWorker`, or anything with its
``submit`` / ``cancel`` / ``pending`` / ``wait``: ``tests/test_search_scheduler.py``
runs the policy on a list).

Two kinds of request share the one search process (:class:`RequestKind`):

* an **edit**'s search: after each edit of the open photo the thorough search (cold
  starts, depth flips) looks for better poses and alternatives; on opening a photo
  that has none (a reopened session, a photo of Solve all), its alternatives only.
  The latest wins: the photo's older edit searches still queued are dropped before
  they cost anything, and the new one goes ahead of Solve all's photos (the user waits
  for it, not for the batch). An answer the user has edited past is dropped by
  :meth:`core.annotate.posing.Posing.offer` (its token and edit count).
* **Solve all**'s search of one photo (:func:`batch_request`), queued behind the
  edits. Each is tagged with the session's generation: opening another session or
  removing a photo (which shifts the photos' indices) starts a new one, and the
  answers of an older generation are dropped here, unseen.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

import numpy as np

from core.annotate.posing import Posing, SearchRequest

#: Solve all's search of a photo is ``posetrace session solve``'s: 3 depth-flip
#: hypotheses (its first answer, their consensus, is the pose kept) from 10 starts,
#: each photo capped at 10 s (the command's ``--max-seconds`` default).
BATCH_HYPOTHESES = 3
BATCH_STARTS = 10
BATCH_SECONDS = 10.0
#: A photo that is not open has no Posing: its batch request carries no edit count and
#: no Posing's token (tokens count from 1), so no Posing's ``offer`` ever takes it; its
#: answer goes to the session (:meth:`core.annotate.workspace.Workspace.take_batch_result`).
NO_VERSION = -1
NO_OWNER = 0
#: How long :meth:`SearchScheduler.wait` blocks by default (tests, scripts): an edit's
#: search is capped at 5 s (``Posing.search_request``) and the search process takes
#: 1-3 s to start, so 30 s is a search that hangs, not a slow one.
WAIT_MS = 30_000


class RequestKind(Enum):
    """What a search was asked for (the module docstring)."""

    EDIT = "edit"
    BATCH = "batch"


@dataclass(frozen=True)
class SearchTag:
    """What a queued search is for: an edit of the photo whose Posing has token
    ``owner``, or Solve all's search of session photo ``item`` in session
    ``generation``."""

    kind: RequestKind
    owner: int = NO_OWNER
    item: int = -1
    generation: int = 0

    @classmethod
    def edit(cls, owner: int) -> SearchTag:
        return cls(RequestKind.EDIT, owner=owner)

    @classmethod
    def batch(cls, item: int, generation: int) -> SearchTag:
        return cls(RequestKind.BATCH, item=item, generation=generation)


def batch_request(constraints: dict, x: Sequence[float] | np.ndarray) -> SearchRequest:
    """Solve all's search of a photo that is not open: its stored constraints, started
    from its stored pose (or the standing pose)."""
    return SearchRequest(
        constraints,
        np.asarray(x, dtype=float),
        NO_VERSION,
        NO_OWNER,
        BATCH_HYPOTHESES,
        BATCH_STARTS,
        BATCH_SECONDS,
    )


class SearchQueue(Protocol):
    """What the scheduler needs of the search process
    (:class:`app.workers.search_worker.SearchWorker`)."""

    def submit(self, tag: Any, request: SearchRequest, first: bool = False) -> None: ...

    def cancel(self, match: Callable[[Any], bool]) -> int: ...

    def pending(self, match: Callable[[Any], bool]) -> int: ...

    def wait(self, timeout: float) -> bool: ...


def _is_batch(tag: Any) -> bool:
    return tag.kind is RequestKind.BATCH


class SearchScheduler:
    """Asks the searches and routes their answers (the module docstring).

    ``posing()`` is the open photo's :class:`~core.annotate.posing.Posing` (the
    window's); answers go to ``on_edit(request, result)`` and ``on_batch(item,
    request, result)`` (``result`` may be an exception: the search failed); ``flush``
    runs after :meth:`wait` (the window processes the events the answers posted)."""

    def __init__(
        self,
        queue: SearchQueue,
        posing: Callable[[], Posing],
        flush: Callable[[], None] = lambda: None,
    ) -> None:
        self.queue = queue
        self.posing = posing
        self.flush = flush
        self.on_edit: Callable[[SearchRequest, Any], None] = lambda request, result: None
        self.on_batch: Callable[[int, SearchRequest, Any], None] = lambda i, r, out: None
        #: bumped when the session's photos are replaced or renumbered
        self.generation = 0

    # ------------------------------------------------------------------ asking
    def start(self, adopt: bool = True) -> bool:
        """After an edit: the open photo's thorough search (the latest wins; whether
        one was asked: not with too few clicks). ``adopt=False`` (a photo just
        opened): its alternatives only, the pose on screen stays."""
        req = self.posing().search_request(adopt=adopt)
        if req is None:
            return False
        # this photo's older searches would only be dropped (another photo's are kept)
        tag = SearchTag.edit(req.owner)
        self.queue.cancel(lambda t: t == tag)
        self.queue.submit(tag, req, first=True)
        return True

    def edit_pending(self, owner: int) -> bool:
        """Whether the search of an edit of the Posing with token ``owner`` is queued
        or running."""
        tag = SearchTag.edit(owner)
        return self.queue.pending(lambda t: t == tag) > 0

    def solve(self, jobs: Sequence[tuple[int, SearchRequest]]) -> int:
        """Queue Solve all's searches, ``(photo index, request)`` each, behind the
        edits; how many."""
        for i, req in jobs:
            self.queue.submit(SearchTag.batch(i, self.generation), req)
        return len(jobs)

    def stop_batch(self) -> int:
        """Drop Solve all's queued photos (the one being solved finishes); how many."""
        return self.queue.cancel(_is_batch)

    def batch_pending(self) -> int:
        """Solve all's photos queued or being solved."""
        return self.queue.pending(_is_batch)

    def batch_running(self) -> bool:
        return self.batch_pending() > 0

    def new_generation(self) -> None:
        """The session's photos were replaced or renumbered: Solve all's answers asked
        before now are dropped when they arrive."""
        self.generation += 1

    # ------------------------------------------------------------------ answers
    def answer(self, tag: SearchTag, request: SearchRequest, result: Any) -> None:
        """A search finished (``result``: a SolveResult or the exception it failed
        with): to whom it goes, or dropped when its session is gone."""
        if tag.kind is RequestKind.EDIT:
            self.on_edit(request, result)
        elif tag.generation == self.generation:
            self.on_batch(tag.item, request, result)

    def wait(self, msecs: int = WAIT_MS) -> bool:
        """Block until no search is queued or running (tests, scripts); whether so."""
        ok = self.queue.wait(msecs / 1000)
        self.flush()
        return ok


def plan_batch(
    workspace: Any, only: Sequence[int] | None = None
) -> list[tuple[int, SearchRequest]]:
    """Solve all's searches, ``(photo index, request)``: every photo of the session
    with clicks that is not skipped (``only``: of those), as ``posetrace session
    solve``. The open photo's request is its Posing's (its answer is offered to it like
    an edit's, dropped if the user edits meanwhile); the others start from their
    stored pose. ``workspace``: a :class:`core.annotate.workspace.Workspace`."""
    todo = []
    session, posing = workspace.session, workspace.posing
    for i in session.solvable():
        if only is not None and i not in only:
            continue
        if i == workspace.index:
            req = posing.search_request()
            if req is not None:
                todo.append((i, req))
            continue
        it = session.items[i]
        todo.append(
            (
                i,
                batch_request(
                    it.constraints, posing.standing_pose() if it.pose is None else it.pose
                ),
            )
        )
    return todo
