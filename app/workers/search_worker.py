"""The thorough searches run in a separate process, not a thread.

The solver is Python and numba code that holds the GIL: a search on a worker *thread*
(about 0.5 s) slowed every mouse move of a drag on the GUI thread from 9 to 37 ms
median (review measurement, 14 clicks held).  A separate process runs on the other
core instead.  It is a plain ``python -m app.workers.search_process`` (not multiprocessing,
whose spawn re-runs the caller's main script), started once with the character and
the prior (1.3-2.9 s to ready with numba's cached kernels, measured on a busy machine) and then fed one
:class:`core.annotate.background.SearchRequest` at a time.  The queue stays here, so queued
requests can be dropped (a newer edit supersedes them) before they cost anything.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QCoreApplication, QObject, Signal

from app.workers.search_process import read_message, write_message
from core.annotate.background import SearchRequest


class SearchError(RuntimeError):
    """A search failed in the search process (its message says why)."""


class SearchWorker(QObject):
    """``submit(tag, request)``; ``done(tag, request, result_or_exception)`` arrives on
    the GUI thread, in submission order."""

    done = Signal(object, object, object)
    #: the process has loaded the character and the prior and compiled its solver
    ready = Signal()
    _reply = Signal(object)  # from the reader thread

    def __init__(self, ch: Any, prior: Any, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._args = (ch, prior)
        self._proc: subprocess.Popen | None = None
        self._queue: list[tuple[Any, SearchRequest]] = []
        self._busy: tuple[Any, SearchRequest] | None = None
        self._retried: SearchRequest | None = None  # resubmitted once after a crash
        self._readers: list[threading.Thread] = []
        self._ready: subprocess.Popen | None = None  # the process that said ready
        self._reply.connect(self._on_reply)

    @property
    def is_ready(self) -> bool:
        """Whether the running process has said it is ready (a first request sent
        before then waits for its start, 1-3 s)."""
        return self._proc is not None and self._ready is self._proc and self._proc.poll() is None

    # ------------------------------------------------------------------ process
    def start(self) -> None:
        """Start the search process now (else on the first submit)."""
        if self._proc is not None and self._proc.poll() is None:
            return
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "app.workers.search_process"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        write_message(self._proc.stdin, self._args)
        reader = threading.Thread(target=self._read, args=(self._proc,), daemon=True)
        reader.start()
        self._readers = [t for t in self._readers if t.is_alive()] + [reader]

    def _read(self, proc: subprocess.Popen) -> None:  # reader thread
        while True:
            try:
                msg = read_message(proc.stdout)
            except Exception:  # EOF: the process ended (closed, or it died)
                msg = ("ended", proc)
            try:  # with the process it came from: a late reply of an old one is dropped
                self._reply.emit((msg[0], msg[1], proc))
            except RuntimeError:  # the window (and this worker) are gone
                return
            if msg[0] == "ended":
                return

    def shutdown(self) -> None:
        self._queue.clear()
        self._busy = None
        proc, self._proc = self._proc, None
        if proc is not None:  # at once: a search in progress is not worth waiting for
            try:
                proc.stdin.close()
            except OSError:
                pass
            proc.kill()
            proc.wait()
        # the reader threads see the end of the pipe and stop: join them, so none of them
        # is still emitting into this object while Qt deletes it at exit (a segfault,
        # seen once in CI as exit code -11 after Quit)
        for t in self._readers:
            t.join(timeout=5)
        self._readers = []

    # ------------------------------------------------------------------ queue
    def submit(self, tag: Any, request: SearchRequest, first: bool = False) -> None:
        """Queue a search; ``first``: ahead of the queue (the user's latest edit should
        not wait behind a batch of photos)."""
        if first:
            self._queue.insert(0, (tag, request))
        else:
            self._queue.append((tag, request))
        self._pump()

    def cancel(self, match: Callable[[Any], bool] = lambda tag: True) -> int:
        """Drop queued (not yet started) requests whose tag matches; how many."""
        keep = [(t, r) for t, r in self._queue if not match(t)]
        n = len(self._queue) - len(keep)
        self._queue = keep
        return n

    def pending(self, match: Callable[[Any], bool] = lambda tag: True) -> int:
        busy = 1 if self._busy is not None and match(self._busy[0]) else 0
        return busy + sum(1 for t, _ in self._queue if match(t))

    def _pump(self) -> None:
        if self._busy is not None or not self._queue:
            return
        self.start()
        self._busy = self._queue.pop(0)
        try:
            write_message(self._proc.stdin, self._busy[1])
        except OSError as exc:  # the process died while idle: a new one, once
            tag, request = self._busy
            self._busy, self._proc = None, None
            if self._retried is not request:
                self._retried = request
                self._queue.insert(0, (tag, request))
                self._pump()
            else:
                self._busy = (tag, request)
                self._finish(SearchError(f"the search process ended ({exc})"))

    def _on_reply(self, msg: Any) -> None:
        kind, payload, proc = msg
        if kind == "ready":
            if proc is self._proc:
                self._ready = proc
                self.ready.emit()
            return
        if kind == "ended":
            if proc is self._proc:
                self._proc = None
                if self._busy is not None:
                    tag, request = self._busy
                    self._busy = None
                    if self._retried is not request:  # once: a new process tries again
                        self._retried = request
                        self._queue.insert(0, (tag, request))
                        self._pump()
                    else:
                        self._busy = (tag, request)
                        self._finish(SearchError("the search process ended twice on this request"))
            return
        if proc is not self._proc or self._busy is None:
            return  # the answer of a process shut down (or replaced) since it was asked
        self._finish(payload if kind == "ok" else SearchError(payload))

    def _finish(self, out: Any) -> None:
        tag, request = self._busy
        self._busy = None
        self.done.emit(tag, request, out)
        self._pump()

    def wait(self, timeout: float = 30.0) -> bool:
        """Block (processing events) until every request finished (tests, closing)."""
        end = time.monotonic() + timeout
        while self.pending() and time.monotonic() < end:
            QCoreApplication.processEvents()
            time.sleep(0.002)
        return not self.pending()
