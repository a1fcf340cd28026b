"""View through the photo camera: the 3D character rendered by pyrender with the
photo's own camera (:class:`core.camera.PinholeCamera`: intrinsics and pose), laid over
the photo semi-transparent, so the fit can be judged where it matters (is the forearm's
thickness where the photo's is, does the head sit on the head).

The render is an item of the photo view's scene, under the skeleton and clicks the
view paints in the foreground, at the photo's pixel scale: a render of ``w x h`` pixels
for a photo of ``W x H`` uses the camera :meth:`~core.camera.PinholeCamera.scaled` to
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
from PySide6.QtWidgets import QGraphicsPixmapItem

from core.events import switch_model
from core.posing import Posing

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
        self.item.setVisible(False)
        self.item.setAcceptedMouseButtons(Qt.NoButton)
        photo_view.scene().addItem(self.item)
        self._last_ms = 0.0
        self._last_end = 0.0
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
        self.item.setVisible(self.enabled)
        self.refresh()

    def _changed(self, kind: str) -> None:
        # once per change of what it shows: a drag step emits "drag" (the target moved)
        # and then "pose" (the solve): one frame, not two
        if kind in ("pose", "camera", "selection"):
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
        elsewhere (raises RuntimeError without OpenGL)."""
        from app.render3d import SkeletonRenderer

        p = self.posing
        w, h = self.render_size()
        if self._renderer is None:
            self._renderer = SkeletonRenderer(p.character, w, h, antialias=False)
        elif self._renderer.ch is not p.character:
            self._renderer.set_character(p.character)
        self._renderer.resize(w, h)
        self._renderer.antialias = p.dragging is None
        highlight = [p.selected] if p.selected else []
        return self._renderer.render(
            p.x, p.camera, highlight=highlight, show_floor=False, rgba=True
        )

    def refresh(self) -> None:
        if not self.enabled or self.posing is None:
            return
        t = time.perf_counter()
        warm = self._renderer is not None  # the first frame also makes the context
        if self.posing.dragging is not None:
            wait = min(PACE * self._last_ms, MAX_WAIT_MS) / 1e3 - (t - self._last_end)
            if wait > 0:  # drawn again once the mouse had its share of the time
                if not self._later.isActive():
                    self._later.start(int(1e3 * wait) + 1)
                return
        self._later.stop()
        try:
            rgba = self.render()
        except (RuntimeError, ValueError) as exc:
            self.failed = str(exc)
            self.item.setVisible(False)
            return
        h, w = rgba.shape[:2]
        img = QImage(rgba.data, w, h, 4 * w, QImage.Format_RGBA8888).copy()
        self.item.setPixmap(QPixmap.fromImage(img))
        cam = self.posing.camera
        self.item.setTransform(QTransform.fromScale(cam.width / w, cam.height / h))
        self.item.setVisible(True)
        self._small = self.posing.dragging is not None
        self._last_end = time.perf_counter()
        if warm:
            self._last_ms = 1e3 * (self._last_end - t)
            self.frame_ms.append(self._last_ms)
            del self.frame_ms[:-1000]

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
