"""The live 3D view: the pose rendered by pyrender (offscreen, EGL) as a shaded
mannequin (:mod:`app.render.mannequin`), orbited with the mouse, the figure kept whole in
view (:meth:`core.geometry.camera.OrbitCamera.framing` on the figure's own surface, so a kick,
raised arms or any proportions fit). Until the user orbits it, it looks from the
figure's home direction (:func:`core.annotate.viewpoint.home_orbit`: three-quarters off
its front or back, on the photo camera's side), re-aimed when a search brings new
alternatives, the proportions change or another photo is shown; a double-click goes
back to it. The head is drawn see-through with a solid rim (:data:`HEAD_ALPHA`), so a
big head (a chibi's) does not hide the chest and arms behind it.  A click on a joint selects it (the model's
:meth:`~core.annotate.posing.Posing.select_joint`); Ctrl+drag turns the selected joint
(:meth:`~core.annotate.posing.Posing.rotate_joint`), as the arrow keys do (``app.window.posing_tools``).
If no OpenGL context can be made it falls back to a line drawing
(:func:`core.photo.plot.draw_pose`) and says so, so the window still works."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from PySide6.QtCore import QPointF, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QImage, QPainter, QPen
from PySide6.QtWidgets import QWidget

from app.render.mannequin import Mannequin
from app.render.render3d import VIEW_HEAD_ALPHA
from app.workers.render_service import render_service
from core.annotate.changes import Change
from core.annotate.joints import joint_label
from core.annotate.posing import Posing
from core.annotate.viewpoint import home_orbit, turn_between
from core.body import kinematics as K
from core.errors import PosetraceError
from core.geometry.camera import OrbitCamera
from core.solve.constraints import Point3D
from core.util.events import switch_model

THROTTLE_MS = 50  # 3D redraws while dragging: at most 20 per second
#: ... and no sooner than this many times the last frame's render time after it: a
#: slow machine gives the mouse (the solve, the photo) the time first
PACE = 3.0
MAX_WAIT_MS = 250  # ... but at least 4 frames a second
DRAG_SCALE = 0.5  # while dragging, frames are rendered at this fraction of the size
PICK_RADIUS_PX = 18.0  # a click this near a joint's centre selects it
CLICK_SLOP_PX = 4.0  # a press and release closer than this is a click, not a drag
TURN_DEG_PER_PX = 0.5  # Ctrl+drag: degrees of turn per pixel of mouse motion
RING = QColor(245, 184, 0)
#: The head's opacity where it faces the eye (its rim is opaque): the body behind it
#: shows through (the view through the photo camera keeps it solid, as the photo is)
HEAD_ALPHA = VIEW_HEAD_ALPHA
#: the home direction is re-aimed only when the figure turned more than this (degrees):
#: small turns after a search do not shake the view
REAIM_DEG = 20.0


class View3D(QWidget):
    """Drag with the left button to orbit, the right (or Shift) to pan, wheel to zoom;
    double-click frames the figure from its home direction; click a joint to select it,
    Ctrl+drag to turn it."""

    #: (message) e.g. the renderer fell back to lines, what a click selected
    hint = Signal(str)
    #: the viewing direction changed (an orbit, a double-click): the thumbnails follow
    turned = Signal()
    #: the view moved to another model (another photo)
    model_switched = Signal(object)

    def __init__(self, posing: Posing, parent=None) -> None:
        super().__init__(parent)
        self.setMinimumSize(240, 240)
        self.setFocusPolicy(Qt.ClickFocus)
        self.orbit = OrbitCamera(azimuth=30.0, elevation=12.0, distance=4.2, target=(0, 0.9, 0))
        #: the wheel's zoom: 1 frames the figure whole, 2 shows it twice as large
        self.zoom = 1.0
        self._renderer = None
        self._mannequin: Mannequin | None = None
        self._mannequin_of = None
        self._fallback: str | None = None
        self._image: QImage | None = None
        self._last: QPointF | None = None
        self._press: QPointF | None = None
        self._mode: str | None = None  # "orbit", "pan", "turn" while a button is down
        self._dirty = True
        self._last_ms = 0.0
        self.frame_ms: list[float] = []  # render-thread ms of the frames made while dragging
        self._small = False  # the picture on screen is a drag's reduced one
        self._size = None  # the widget size the picture was rendered for
        #: keep the figure framed as the pose changes (the orbit and zoom stay); a pan
        #: turns it off, a double-click turns it back on
        self.follow = True
        #: look from the figure's home direction (an orbit by mouse turns it off, a
        #: double-click back on)
        self.home = True
        self._aimed_for: tuple | None = None  # the alternatives the view was aimed for
        self._throttle = QTimer(self)
        self._throttle.setSingleShot(True)
        self._throttle.setInterval(THROTTLE_MS)
        self._throttle.timeout.connect(self._follow)
        self.posing = posing
        self.set_posing(posing)

    def set_posing(self, posing: Posing) -> None:
        switch_model(getattr(self, "posing", None), posing, self._model_changed)
        self.posing = posing
        self.aim(force=True)
        self.frame()
        self.model_switched.emit(posing)

    def aim(self, force: bool = False) -> bool:
        """Turn to the figure's home direction (while :attr:`home`), if it is more than
        :data:`REAIM_DEG` away (or ``force``); returns whether the view turned. The
        framing is the caller's (:meth:`frame`)."""
        p = self.posing
        self._aimed_for = tuple(id(h) for h in p.hypotheses)
        if not self.home:
            return False
        self.figure_points()  # the mannequin of this figure, for its thickness
        new = home_orbit(p.character, p.x, self.orbit, p.camera, self._mannequin.thickness)
        if not force and turn_between(new, self.orbit) <= REAIM_DEG:
            return False
        self.orbit = new
        return True

    def figure_points(self) -> np.ndarray:
        """The figure's surface (the mannequin's vertices) in the pose on screen: what
        framing keeps in view."""
        ch = self.posing.character
        if self._mannequin is None or self._mannequin_of is not ch:
            r = self._renderer
            built = r.mannequin if r is not None and r.ch is ch else Mannequin.build(ch)
            self._mannequin, self._mannequin_of = built, ch
        P, W = K.world_transforms(ch, self.posing.x)
        return self._mannequin.vertices(P, W)[0]

    def frame(self, fit: bool = True) -> None:
        """Frame the figure whole, keeping the viewing direction and the zoom;
        ``fit=False`` only re-aims at it (the distance stays)."""
        w, h = max(self.width(), 16), max(self.height(), 16)
        framed = self.orbit.framing(self.figure_points(), w, h)
        self.orbit = (
            framed.dolly(self.zoom) if fit else replace(framed, distance=self.orbit.distance)
        )
        self._invalidate()

    def _follow(self) -> None:
        if self.follow:
            self.frame()
        else:
            self._invalidate()

    def _model_changed(self, kind: Change) -> None:
        moving = self.posing.dragging is not None or self._mode == "turn"
        if moving and kind in (Change.POSE, Change.DRAG):
            # while dragging, at most one render per THROTTLE_MS: a software-GL frame
            # takes 10-30 ms and the photo view must keep up with the mouse
            if not self._throttle.isActive():
                pace = min(max(THROTTLE_MS, PACE * self._last_ms), MAX_WAIT_MS)
                self._throttle.start(int(pace))
            return
        if kind == Change.POSE and self.follow:
            self.frame()  # the figure stays framed while the user poses it
        elif kind in (Change.HYPOTHESES, Change.PROPORTIONS) and self._reaim(kind):
            self._throttle.stop()
            self.frame()
            self.turned.emit()  # the thumbnails follow
        elif kind in (
            Change.HYPOTHESES,
            Change.CONSTRAINTS,
            Change.POSE,
            Change.SELECTION,
            Change.PROPORTIONS,
        ):
            self._throttle.stop()
            if self.follow and kind != Change.SELECTION:
                self.frame()
            else:
                self._invalidate()

    def _reaim(self, kind: str) -> bool:
        """New alternatives (not a Tab among the same ones) or new proportions: aim
        again at the home direction; whether the view turned."""
        p = self.posing
        if p.dragging is not None or self._mode is not None:
            return False
        if kind == Change.HYPOTHESES and tuple(id(h) for h in p.hypotheses) == self._aimed_for:
            return False
        return self.aim()

    def _invalidate(self) -> None:
        self._dirty = True
        self.update()

    # ------------------------------------------------------------------ the selection
    def camera(self):
        """The view's pinhole camera at the widget's size (what picking projects with)."""
        return self.orbit.camera(max(self.width(), 16), max(self.height(), 16))

    def joint_at(self, pos: QPointF) -> str | None:
        """The joint that can turn nearest the widget position ``pos`` (within
        :data:`PICK_RADIUS_PX`), the nearest to the eye when several are."""
        ch = self.posing.character
        P = K.joint_positions(ch, self.posing.x)
        cam = self.camera()
        uv, front = cam.project(P, return_in_front=True)
        d = np.linalg.norm(uv - [pos.x(), pos.y()], axis=1)
        movable = np.array([jt.kind != "rigid" for jt in ch.joints])
        ok = front & movable & (d <= PICK_RADIUS_PX)
        if not ok.any():
            return None
        # the nearest in the image, ties (a hip behind the pelvis) to the nearer one
        score = d + 0.5 * cam.depth_of(P)
        return ch.names[int(np.flatnonzero(ok)[np.argmin(score[ok])])]

    def turn_axes(self) -> dict[str, np.ndarray]:
        """World directions the arrow keys and Ctrl+drag turn about: the view's
        vertical ('up'), horizontal ('right') and viewing ('toward', pointing at the
        eye) axes."""
        R = self.camera().R
        return {"up": -R[1], "right": R[0], "toward": -R[2]}

    # ------------------------------------------------------------------ rendering
    def render_image(self, scale: float = 1.0) -> np.ndarray:
        """The current view as an RGB array (what the widget shows; ``scale``: at that
        fraction of the widget's size, as while dragging), rendered now."""
        job = self._frame_job(scale)
        if job is not None:
            try:
                return render_service().call(job)
            except Exception as exc:  # no GL context here: draw lines instead
                self._fall_back(exc)
        w, h = self._frame_size(scale)
        return self._line_image(w, h)

    def _frame_size(self, scale: float) -> tuple[int, int]:
        return max(int(self.width() * scale), 16), max(int(self.height() * scale), 16)

    def _frame_job(self, scale: float):
        """A function that renders the view as it is now, on the render thread
        (:mod:`app.workers.render_service`); what it needs is taken here, on the GUI thread,
        so the view may change while it runs.  None once OpenGL failed."""
        if self._fallback is not None:
            return None
        w, h = self._frame_size(scale)
        p = self.posing
        targets = [np.asarray(c.target) for c in p.cset.enabled() if isinstance(c, Point3D)]
        # the points held in 3D (pins, 3D targets) and the selected joint; 2D clicks are
        # shown on the photo, the alternatives in the thumbnails (app.window.alternatives)
        names = sorted(
            {
                c.point
                for c in p.cset.enabled()
                if isinstance(c, Point3D) and isinstance(c.point, str)
            }
            | ({p.selected} if p.selected else set())
        )
        ch, x, orbit = p.character, p.x.copy(), self.orbit
        # multisampling costs 2.5x on software GL: off while the user drags
        antialias = p.dragging is None and self._mode is None
        t3d = np.array(targets) if targets else None
        if self._renderer is None:
            from app.render.render3d import SkeletonRenderer

            self._renderer = SkeletonRenderer(ch, w, h)  # no GL yet: that is render's
        r = self._renderer

        def job() -> np.ndarray:
            r.set_character(ch)  # the photo's (fitted) figure
            r.resize(w, h)
            r.antialias = antialias
            return r.render(x, orbit, highlight=names, targets3d=t3d, head_alpha=HEAD_ALPHA)

        return job

    def _fall_back(self, exc: Exception) -> None:
        if self._fallback is None:
            self._fallback = str(exc)
            self.hint.emit(f"3D view: OpenGL unavailable ({exc}); showing lines")

    def _show(self, rgb: np.ndarray, small: bool, size) -> None:
        rgb = np.ascontiguousarray(rgb)
        h, w = rgb.shape[:2]
        self._image = QImage(rgb.data, w, h, 3 * w, QImage.Format_RGB888).copy()
        self._dirty, self._small, self._size = False, small, size

    def _frame_ready(self, res, ms: float, size) -> None:
        """A frame from the render thread (GUI thread)."""
        if self.posing.dragging is None and self._mode != "turn":
            self.update()  # let go meanwhile: the still frame is drawn full size instead
            return
        if isinstance(res, Exception):
            self._fall_back(res)
            self._dirty = True
        else:
            dirty = self._dirty  # the pose moved again meanwhile: that frame follows
            self._show(res, True, size)
            self._dirty = dirty
            self._last_ms = ms
            self.frame_ms.append(ms)
            del self.frame_ms[:-1000]
        self.update()

    def _line_image(self, w: int, h: int) -> np.ndarray:
        from core.photo.plot import draw_pose

        img = np.full((h, w, 3), 235, np.uint8)
        draw_pose(img, self.posing.character, self.posing.x, self.orbit.camera(w, h), 2)
        return img[:, :, ::-1].copy()  # draw_pose draws BGR

    def paintEvent(self, event) -> None:
        busy = self.posing.dragging is not None or self._mode == "turn"
        stale = self._image is None or (not busy and (self._small or self._size != self.size()))
        if busy and self._dirty and self._image is not None and self._fallback is None:
            # while the user drags, the frame is rendered on the render thread and shown
            # when it is ready (the picture on screen meanwhile is the last one): the
            # mouse and the photo never wait for OpenGL
            job = self._frame_job(DRAG_SCALE)
            if job is not None:
                self._dirty = False
                size = self.size()
                render_service().submit(
                    ("view3d", id(self)), job, lambda res, ms: self._frame_ready(res, ms, size)
                )
        elif self._dirty or stale:
            t = time.perf_counter()
            warm = self._renderer is not None  # the first frame also makes the context
            self._show(self.render_image(DRAG_SCALE if busy else 1.0), busy, self.size())
            if warm:
                self._last_ms = 1e3 * (time.perf_counter() - t)
        painter = QPainter(self)
        painter.setRenderHint(QPainter.Antialiasing)
        painter.setRenderHint(QPainter.SmoothPixmapTransform)
        painter.fillRect(self.rect(), QColor(235, 235, 235))
        painter.drawImage(self.rect(), self._image)
        p = self.posing
        painter.setPen(QColor(60, 60, 60))
        if len(p.hypotheses) > 1:
            painter.drawText(
                8,
                18,
                f"pose {p.hypothesis_index + 1} of {len(p.hypotheses)} (Tab: next alternative)",
            )
        if p.selected:
            self._paint_ring(painter)
        painter.end()

    def _paint_ring(self, painter: QPainter) -> None:
        """The selected joint: a ring around it and what turns it."""
        ch = self.posing.character
        j = ch.joint_index(self.posing.selected)
        P = K.joint_positions(ch, self.posing.x)[j]
        cam = self.camera()
        uv, front = cam.project(P, return_in_front=True)
        if front:
            # around the highlight ball the renderer draws there
            ball = 1.3 * self._thickness(j) + 0.01
            r = 6.0 + cam.fy * ball / max(cam.depth_of(P), 1e-3)
            painter.setPen(QPen(RING, 2.0))
            painter.setBrush(Qt.NoBrush)
            painter.drawEllipse(QPointF(*uv), r, r)
        painter.setPen(QColor(60, 60, 60))
        h = self.height()
        painter.drawText(8, h - 26, f"{joint_label(ch, self.posing.selected)} selected:")
        painter.drawText(8, h - 8, "arrows, [ ], comma / period or Ctrl+drag turn it; Esc lets go")

    def _thickness(self, j: int) -> float:
        if self._mannequin is None or self._mannequin_of is not self.posing.character:
            self.figure_points()
        return float(self._mannequin.thickness[j])

    # ------------------------------------------------------------------ input
    def mousePressEvent(self, event) -> None:
        self._last = self._press = event.position()
        if event.button() == Qt.LeftButton and event.modifiers() & Qt.ControlModifier:
            self._mode = "turn" if self.posing.selected else None
            if not self.posing.selected:
                self.hint.emit("click a joint first to select it, then Ctrl+drag turns it")
        elif event.buttons() & Qt.RightButton or event.modifiers() & Qt.ShiftModifier:
            self._mode = "pan"
        else:
            self._mode = "orbit"

    def mouseMoveEvent(self, event) -> None:
        if self._last is None or self._mode is None:
            return
        d = event.position() - self._last
        moved = (event.position() - self._press).manhattanLength() >= CLICK_SLOP_PX
        if not moved:
            return
        self._last = event.position()
        if self._mode == "pan":
            self.orbit = self.orbit.pan(-d.x(), d.y(), max(self.height(), 1))
            self.follow = False  # the user aims the view now (double-click: follow again)
        elif self._mode == "turn":
            axes = self.turn_axes()
            axis = d.x() * axes["up"] + d.y() * axes["right"]
            deg = TURN_DEG_PER_PX * float(np.hypot(d.x(), d.y()))
            if deg > 0:
                try:
                    self.posing.rotate_joint(axis, deg)
                except PosetraceError as exc:
                    self.hint.emit(f"Not done: {exc}")
            return
        else:
            self.orbit = self.orbit.orbit(-0.4 * d.x(), 0.4 * d.y())
            self._orbited = True
            self.home = False  # the user aims the view now (double-click: home again)
        self._invalidate()

    def mouseReleaseEvent(self, event) -> None:
        press, mode = self._press, self._mode
        self._last = self._press = self._mode = None
        if getattr(self, "_orbited", False):
            self._orbited = False
            if self.follow:
                self.frame()  # seen from elsewhere the figure has another extent
            self.turned.emit()
        elif mode == "turn":
            self._invalidate()
            self.edit_finished()
        elif (
            press is not None
            and event.button() == Qt.LeftButton
            and (event.position() - press).manhattanLength() < CLICK_SLOP_PX
        ):
            name = self.joint_at(event.position())
            self.posing.select_joint(name)
            ch = self.posing.character
            self.hint.emit(
                f"selected the {joint_label(ch, name)}: the arrow keys turn it"
                if name
                else "no joint selected"
            )

    def mouseDoubleClickEvent(self, event) -> None:
        self.follow, self.zoom, self.home = True, 1.0, True
        self.aim(force=True)
        self.frame()
        self.turned.emit()

    def wheelEvent(self, event) -> None:
        f = 1.001 ** event.angleDelta().y()
        self.zoom = min(max(self.zoom * f, 0.1), 20.0)
        self.orbit = self.orbit.dolly(f)
        self._invalidate()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        if self.follow:
            self.frame()

    #: called after a turn by mouse finished (the window starts the thorough search)
    def edit_finished(self) -> None:
        cb = getattr(self, "on_edit_finished", None)
        if cb:
            cb()

    def closeEvent(self, event) -> None:
        self.close_renderer()
        super().closeEvent(event)

    def close_renderer(self) -> None:
        r, self._renderer = self._renderer, None
        if r is not None:
            render_service().call(r.close)  # where its context is used
