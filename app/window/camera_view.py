"""View through the photo camera: the 3D character rendered by pyrender with the
photo's own camera (:class:`core.geometry.camera.PinholeCamera`: intrinsics and pose), laid over
the photo semi-transparent, so the fit can be judged where it matters (is the forearm's
thickness where the photo's is, does the head sit on the head).

The render is an item of the photo view's scene, under the skeleton and clicks the
view paints in the foreground, at the photo's pixel scale: a render of ``w x h`` pixels
for a photo of ``W x H`` uses the camera :meth:`~core.geometry.camera.PinholeCamera.scaled` to
``w x h`` and is stretched back by ``W / w``, pixel edge on pixel edge, so every point
lands where ``camera.project`` puts it. It is rendered no larger than the photo is
shown on screen, and while the user drags at half that (:data:`DRAG_SCALE`) and paced
(:data:`PACE`: a slow frame is not redrawn at every mouse move), full size again on
release; each frame's time is kept in :attr:`CameraView.frame_ms` (``posetrace bench
drag --window``'s ``overlay_frame_ms``).
"""

from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import QObject, Qt, QTimer
from PySide6.QtGui import QImage, QPixmap, QTransform
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPixmapItem

from app.workers.render_service import render_service
from core.annotate.changes import Change
from core.annotate.posing import Posing
from core.util.events import switch_model

OPACITY = 0.55
DRAG_SCALE = 0.5  # of the on-screen size, while a drag is in progress
#: While dragging, a frame waits until this many times the last frame's render time
#: has passed since it ended (at most 1 / (1 + PACE) of the GUI thread goes to it; the
#: mouse is never kept waiting by a slow renderer). The last pose is always drawn.
PACE = 1.5
MAX_WAIT_MS = 250  # but a frame at least 4 times a second
MAX_SIDE = 1600  # pixels: the render's longest side at most
SIZE_STEP = 16  # render sizes are multiples of this (no new framebuffer per zoom step)


class CameraView(QObject):
    """The camera-view overlay of one photo view (off until :meth:`set_enabled`)."""

    def __init__(self, photo_view, posing: Posing) -> None:
        super().__init__(photo_view)
        self.view = photo_view
        self.enabled = False
        self._renderer = None
        self.failed: str | None = None
        self.frame_ms: list[float] = []  # every render's time, for the benchmark
        self.item = QGraphicsPixmapItem()
        self.item.setZValue(1.0)  # over the photo; the overlay is painted over both
        self.item.setOpacity(OPACITY)
        self.item.setTransformationMode(Qt.SmoothTransformation)
        # scaled to the screen once per frame, not at every repaint of the photo
        self.item.setCacheMode(QGraphicsItem.DeviceCoordinateCache)
        self.item.setVisible(False)
        self.item.setAcceptedMouseButtons(Qt.NoButton)
        photo_view.scene().addItem(self.item)
        photo_view.photo_changed.connect(self.refresh)  # none on the canvas without a photo
        self._last_ms = 0.0
        self._last_end = 0.0
        self._in_flight = False  # a drag's frame is on the render thread
        self._small = False  # the picture on screen is a drag's reduced one
        self._later = QTimer(self)
        self._later.setSingleShot(True)
        self._later.timeout.connect(self.refresh)
        self.posing: Posing | None = None
        self.set_posing(posing)

    # ------------------------------------------------------------------ model
    def set_posing(self, posing: Posing) -> None:
        switch_model(self.posing, posing, self._changed)
        self.posing = posing
        self.refresh()

    def set_enabled(self, on: bool) -> None:
        self.enabled = bool(on)
        self.item.setVisible(self.enabled and self.view.photo_open)
        self.refresh()

    def _changed(self, kind: Change) -> None:
        # once per change of what it shows: a drag step emits DRAG (the target moved)
        # and then POSE (the solve): one frame, not two
        if kind in (Change.POSE, Change.CAMERA, Change.SELECTION):
            self.refresh()
        elif self._small and self.posing.dragging is None:  # the drag ended: full size
            self.refresh()

    # ------------------------------------------------------------------ rendering
    def render_size(self) -> tuple[int, int]:
        """The render's size: the photo's as shown on screen (never more than the
        photo's own), halved while dragging, in steps of :data:`SIZE_STEP`."""
        cam = self.posing.camera
        shown = abs(self.view.transform().m11()) * self.view.devicePixelRatioF()
        s = min(1.0, shown if shown > 0 else 1.0, MAX_SIDE / max(cam.width, cam.height))
        if self.posing.dragging is not None:
            s *= DRAG_SCALE
        w = max(SIZE_STEP, int(round(cam.width * s / SIZE_STEP)) * SIZE_STEP)
        h = max(SIZE_STEP, int(round(cam.height * s / SIZE_STEP)) * SIZE_STEP)
        return min(w, cam.width), min(h, cam.height)

    def render(self) -> np.ndarray:
        """RGBA (h, w, 4): the character through the photo's camera, transparent
        elsewhere, rendered now (raises RuntimeError without OpenGL)."""
        return render_service().call(self._frame_job())

    def _frame_job(self):
        """A function rendering the overlay as it is now, on the render thread
        (:mod:`app.workers.render_service`); its inputs are taken here, on the GUI thread."""
        from app.render.render3d import SkeletonRenderer

        p = self.posing
        w, h = self.render_size()
        ch, x, cam = p.character, p.x.copy(), p.camera
        antialias = p.dragging is None
        highlight = [p.selected] if p.selected else []
        if self._renderer is None:
            self._renderer = SkeletonRenderer(ch, w, h, antialias=False)  # GL: on render
        r = self._renderer

        def job() -> np.ndarray:
            r.set_character(ch)
            r.resize(w, h)
            r.antialias = antialias
            return r.render(x, cam, highlight=highlight, show_floor=False, rgba=True)

        return job

    def refresh(self) -> None:
        if not self.enabled or self.posing is None:
            return
        if not self.view.photo_open:  # the blank canvas before a photo: no figure on it
            self.item.setVisible(False)
            return
        t = time.perf_counter()
        dragging = self.posing.dragging is not None
        if dragging:
            wait = min(PACE * self._last_ms, MAX_WAIT_MS) / 1e3 - (t - self._last_end)
            if wait > 0 or self._in_flight:  # drawn again once the last frame is shown
                if not self._later.isActive():
                    self._later.start(int(1e3 * max(wait, 0.0)) + 1)
                return
        self._later.stop()
        cam = self.posing.camera
        try:
            job = self._frame_job()
        except (RuntimeError, ValueError) as exc:
            self._failed(exc)
            return
        if dragging:
            # on the render thread, shown when ready: the mouse never waits for OpenGL
            self._in_flight = True
            render_service().submit(
                ("camera_view", id(self)), job, lambda res, ms: self._ready(res, ms, cam, True)
            )
            return
        warm = self._renderer is not None and self._renderer.has_context
        try:
            rgba = render_service().call(job)
        except (RuntimeError, ValueError) as exc:
            self._failed(exc)
            return
        self._show(rgba, cam, False)
        if warm:
            self._last_ms = 1e3 * (time.perf_counter() - t)
            self.frame_ms.append(self._last_ms)
            del self.frame_ms[:-1000]

    def _failed(self, exc: Exception) -> None:
        self.failed = str(exc)
        self.item.setVisible(False)

    def _ready(self, res, ms: float, cam, small: bool) -> None:
        """A frame from the render thread (GUI thread)."""
        self._in_flight = False
        if not self.enabled or self.posing is None:
            return
        if self.posing.dragging is None:  # let go meanwhile: release drew it full size
            if self._small:
                self.refresh()
            return
        if isinstance(res, Exception):
            self._failed(res)
            return
        self._show(res, cam, small)
        self._last_ms = ms
        self.frame_ms.append(ms)
        del self.frame_ms[:-1000]

    def _show(self, rgba: np.ndarray, cam, small: bool) -> None:
        h, w = rgba.shape[:2]
        img = QImage(rgba.data, w, h, 4 * w, QImage.Format_RGBA8888).copy()
        self.item.setPixmap(QPixmap.fromImage(img))
        self.item.setTransform(QTransform.fromScale(cam.width / w, cam.height / h))
        self.item.setVisible(True)
        self._small = small
        self._last_end = time.perf_counter()

    def close(self) -> None:
        r, self._renderer = self._renderer, None
        if r is not None:
            render_service().call(r.close)  # where its context is used
