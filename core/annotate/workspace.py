"""The session as the window edits it: which photo is open, the
:class:`~core.annotate.posing.Posing` of every photo opened (so each keeps its undo
history while the window is open), and the copy of the open photo's work back into
the :class:`~core.annotate.session.Session`.

Plain Python (the window's session commands, :mod:`app.window.session_controller`,
ask what to open and show the result; ``tests/test_workspace.py`` drives this
without Qt). The rules it keeps:

* a photo's Posing is reused when it is opened again while its constraints are the
  session's (its undo history stays); built afresh from the session otherwise (the
  constraints changed there: a keypoint import, a detection, Solve all);
* copying the open photo into the session happens only when its constraints, pose or
  Posing changed since the last copy: browsing photos is not an edit, and does not
  mark the session unsaved;
* a photo is *posed* when its clicks pin the figure down
  (:func:`core.annotate.posing.determined`, as ``posetrace session solve``); a skipped
  photo stays skipped.
"""

from __future__ import annotations

from typing import Any

from core.annotate.clicks import solved_status
from core.annotate.posing import Posing, SearchRequest
from core.annotate.session import Session, SessionItem
from core.body.skeleton import Character
from core.errors import PosetraceError
from core.solve.sketch import rederive_sketches

#: The canvas while no photo is open (width, height in pixels): the standing figure in
#: the camera of a 4:3 landscape photo, until a photo gives its own.
BLANK_SIZE = (1280, 960)


class Workspace:
    """The open session, its open photo and the photos' Posings (module docstring)."""

    def __init__(self, ch: Character, prior: Any, session: Session | None = None) -> None:
        self.character = ch
        self.prior = prior
        self.session = session or Session.new(ch)
        #: the open photo's index in the session (None: no photo open)
        self.index: int | None = None
        #: the open photo's Posing (a blank canvas's while no photo is open)
        self.posing = Posing.for_image(ch, prior, *BLANK_SIZE)
        self._posings: dict[int, Posing] = {}  # per photo, to keep each one's undo history
        self._stored: tuple | None = None  # what store_current last copied

    # ------------------------------------------------------------------ the open photo
    def blank(self) -> Posing:
        """No photo open: a blank canvas with the standing figure."""
        self.posing = Posing.for_image(self.character, self.prior, *BLANK_SIZE)
        return self.posing

    def open(self, i: int) -> Posing:
        """Make photo ``i`` the open one, with its Posing (the one kept from an earlier
        visit when the session's constraints are still its own). Raises PosetraceError
        (naming the image) when the stored photo cannot be posed; the open photo stays."""
        item = self.session.items[i]
        cset = self.session.constraint_set(i, self.character)
        cached = self._posings.get(i)
        if cached is not None and cached.cset.to_dict() == cset.to_dict():
            posing = cached  # the photo's undo history is kept while the window is open
        else:
            try:
                posing = Posing(self.character, self.prior, cset, item.pose)
            except PosetraceError as exc:  # e.g. a hand-edited session without a camera
                raise PosetraceError(f"{item.image}: {exc}") from None
            self._posings[i] = posing
        self.posing = posing
        self.index = i
        self._stored = self._stamp()
        self.session.select(i)
        return posing

    def _stamp(self) -> tuple:
        p = self.posing
        return (self.index, id(p), p.edits, p.x.tobytes())

    def status_of(self, i: int, p: Posing) -> str:
        """Photo ``i``'s status with Posing ``p``: posed when the clicks pin the figure
        down; skipped stays skipped."""
        if self.session.items[i].status == "skipped":
            return "skipped"
        return p.solved_status()

    def store_current(self) -> bool:
        """Copy the open photo's constraints and pose into the session, when they
        changed since the last copy; whether a copy was made. Raises PosetraceError
        when the session refuses them (the copy counts as made: it is not retried
        until the photo changes again)."""
        if self.index is None:
            return False
        stamp = self._stamp()
        if stamp == self._stored:
            return False
        self._stored = stamp
        p = self.posing
        self.session.update_item(
            self.index,
            constraints=p.cset.to_dict(),
            pose=[float(v) for v in p.x],
            status=self.status_of(self.index, p),
        )
        return True

    def toggle_skip(self) -> str:
        """The open photo skipped, or (skipped already) back to posed / to do; its new
        status. Raises PosetraceError when no photo is open."""
        i = self.index
        if i is None:
            raise PosetraceError("no photo open: File > Open photos… (Ctrl+O) first")
        if self.session.items[i].status == "skipped":
            status = self.posing.solved_status()
        else:
            status = "skipped"
        self.session.update_item(i, status=status)
        return status

    # ------------------------------------------------------------------ the photos
    def replace_session(self, session: Session) -> None:
        """Another session: no photo open, no Posing kept."""
        self.session = session
        self.index = None
        self._posings.clear()

    def remove(self, i: int) -> SessionItem:
        """Take photo ``i`` out of the session (the later photos' Posings move down
        one); no photo is open afterwards."""
        item = self.session.remove(i)
        self._posings = {(k if k < i else k - 1): v for k, v in self._posings.items() if k != i}
        self.index = None
        return item

    def forget(self, i: int) -> None:
        """Drop photo ``i``'s Posing (and its undo history): it is rebuilt from the
        session the next time the photo is opened (its constraints changed there)."""
        self._posings.pop(i, None)

    def kept(self, i: int) -> Posing | None:
        """Photo ``i``'s Posing kept from a visit, if any."""
        return self._posings.get(i)

    # ------------------------------------------------------------------ search answers
    def offer_elsewhere(self, request: SearchRequest, result: Any) -> int | None:
        """A search answer the open photo did not take: a photo the user left while
        its search ran may (its Posing's ``offer``); then it is copied into the
        session. The photo's index, or None. Raises PosetraceError when the session
        refuses the copy (the Posing has taken the answer)."""
        for k, p in self._posings.items():
            if p is not self.posing and p.offer(request, result):
                self.session.update_item(
                    k,
                    constraints=p.cset.to_dict(),
                    pose=[float(v) for v in p.x],
                    status=self.status_of(k, p),
                )
                return k
        return None

    def take_batch_result(self, i: int, request: SearchRequest, result: Any) -> bool:
        """Solve all's answer for photo ``i`` (not the open one) into the session, with
        its figure, unless the photo's constraints changed since it was asked; whether
        taken. Its kept Posing is dropped (stale now: reopening the photo builds it from
        the stored pose). Raises PosetraceError when the session refuses it."""
        items = self.session.items
        if i >= len(items) or items[i].constraints != request.constraints:
            return False
        self._posings.pop(i, None)
        cset = self.session.constraint_set(i, self.character)
        rederive_sketches(cset)  # hand-written strokes count, as in session solve
        status = solved_status(cset)
        self.session.set_result(i, result, status=status)
        return True
