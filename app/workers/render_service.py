"""Every OpenGL render of the window runs on one render thread, not the GUI thread.

A software-GL frame of the mannequin takes 15-25 ms (``posetrace bench drag``'s
``render``), and while the user drags a joint the 3D view and the camera view over the
photo both want new frames: on the GUI thread those frames were most of the time per
mouse move (``bench drag --window``). Most of a frame is spent inside OpenGL calls,
which release the GIL, so a thread takes it off the GUI thread for real.

Two ways in:

* :meth:`RenderService.call` runs a function on the render thread and waits for it
  (a still view, Save picture, the thumbnails): the result or the exception comes back;
* :meth:`RenderService.submit` queues a frame under a key and returns at once; a newer
  frame under the same key replaces one not yet started (a drag never falls behind),
  and ``done(result, ms)`` arrives on the GUI thread.

Renderers (:class:`app.render.render3d.SkeletonRenderer`) are made by the views as before;
their GL work (``render``, ``close``) is what goes through here, so one context is
never current on two threads at once.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QCoreApplication, QObject, Signal

_NONE = object()  # no job running (a key may be None: the synchronous calls)


class _Job:
    __slots__ = ("fn", "done", "result", "error", "finished", "ms")

    def __init__(self, fn: Callable[[], Any], done: Callable[[Any, float], None] | None):
        self.fn, self.done = fn, done
        self.result: Any = None
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self.ms = 0.0


class RenderService(QObject):
    """The render thread and its queue (one per process: :func:`render_service`)."""

    _finished = Signal(object)  # a submitted job, back on the GUI thread

    def __init__(self) -> None:
        super().__init__()
        self._cond = threading.Condition()
        self._queue: list[tuple[Any, _Job]] = []  # (key or None, job), oldest first
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._running_key: Any = _NONE  # the key of the job running (None: a call)
        self._undelivered = 0  # submitted jobs run but not yet delivered
        self._finished.connect(self._deliver)

    # ------------------------------------------------------------------ public
    def call(self, fn: Callable[[], Any]) -> Any:
        """``fn()`` on the render thread, waited for: its result, or its exception."""
        if threading.current_thread() is self._thread:  # a job calling back in
            return fn()
        job = _Job(fn, None)
        self._put(None, job)
        job.finished.wait()
        if job.error is not None:
            raise job.error
        return job.result

    def submit(self, key: Any, fn: Callable[[], Any], done: Callable[[Any, float], None]) -> None:
        """Queue ``fn`` under ``key``, replacing a queued (not started) job of that key;
        ``done(result_or_exception, ms)`` is called on the GUI thread when it ran."""
        self._put(key, _Job(fn, done))

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Wait until every queued job ran and was delivered (tests, benches)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self._cond:
                idle = not self._queue and self._running_key is _NONE
            QCoreApplication.processEvents()
            if idle and not self._undelivered:
                return True
            time.sleep(0.002)
        return False

    def shutdown(self) -> None:
        """Run what is queued, then stop the thread (the window closes)."""
        with self._cond:
            thread, self._stopping = self._thread, True
            self._cond.notify_all()
        if thread is not None:
            thread.join(timeout=30)
        with self._cond:
            self._thread, self._stopping = None, False

    # ------------------------------------------------------------------ the thread
    def _put(self, key: Any, job: _Job) -> None:
        with self._cond:
            if key is not None:
                self._queue = [(k, j) for k, j in self._queue if k != key]
            self._queue.append((key, job))
            if self._thread is None or not self._thread.is_alive():
                # the GUI thread gets the GIL back within 1 ms, not Python's default 5,
                # when the render thread runs Python between its OpenGL calls
                sys.setswitchinterval(min(sys.getswitchinterval(), 0.001))
                self._thread = threading.Thread(target=self._run, name="render", daemon=True)
                self._thread.start()
            self._cond.notify_all()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stopping:
                    self._cond.wait()
                if not self._queue:  # stopping, nothing left
                    self._running_key = _NONE
                    return
                key, job = self._queue.pop(0)
                self._running_key = key
                if job.done is not None:
                    self._undelivered += 1
            t = time.perf_counter()
            try:
                job.result = job.fn()
            except BaseException as exc:  # the caller decides what an error means
                job.error = exc
            job.ms = 1e3 * (time.perf_counter() - t)
            with self._cond:
                self._running_key = _NONE
            job.finished.set()
            if job.done is not None:
                try:
                    self._finished.emit(job)
                except RuntimeError:  # the application is gone
                    return

    def _deliver(self, job: _Job) -> None:  # GUI thread
        with self._cond:
            self._undelivered -= 1
        job.done(job.error if job.error is not None else job.result, job.ms)


_service: RenderService | None = None


def render_service() -> RenderService:
    """The process's render thread (made on first use, on the GUI thread)."""
    global _service
    if _service is None:
        _service = RenderService()
    return _service
