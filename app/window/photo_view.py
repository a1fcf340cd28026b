"""The photo with the skeleton and the constraints drawn over it; mouse input becomes
:class:`core.annotate.posing.Posing` calls.

Scene coordinates are the photo's pixels (x right, y down), the same as the
constraints' targets, so nothing here converts units.  The overlay is painted in
:meth:`PhotoView.drawForeground` from the model each time it changes; the view keeps no
copy of the constraints.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QLineF, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QImage, QPainter, QPainterPath, QPen, QPixmap
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPixmapItem, QGraphicsScene, QGraphicsView

from core.annotate.changes import Change
from core.annotate.posing import NEXT_LANDMARK, Posing
from core.body.names import point_name
from core.body.skeleton import LANDMARKS
from core.errors import ConstraintError, ImageError
from core.photo import plot
from core.photo.images import read_image
from core.solve.constraints import Distance2D, Fixed, Orientation2D, Point3D
from core.solve.feedback import never_met
from core.util.events import switch_model


def read_photo(path) -> tuple[QImage | None, str | None]:
    """A photo as every reader of posetrace sees it, for the window: decoded by
    :func:`core.photo.images.read_image` (its header checked first: never a FIFO, a
    device, nor over 100 megapixels; EXIF orientation applied by OpenCV in every format,
    PNG's eXIf and WebP included, where Qt's reader did not rotate and the clicks fell
    beside a camera of the rotated size). ``(None, reason)`` when it cannot be read."""
    try:
        bgr = read_image(path)
    except ImageError as exc:
        msg, prefix = str(exc), f"{path}: "
        return None, msg[len(prefix) :] if msg.startswith(prefix) else msg
    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
    h, w = rgb.shape[:2]
    return QImage(rgb.data, w, h, 3 * w, QImage.Format_RGB888).copy(), None


# the colours of core.photo.plot's pictures and the 3D view (BGR there)
LEFT = QColor(*reversed(plot.LEFT))
RIGHT = QColor(*reversed(plot.RIGHT))
CENTRE = QColor(70, 70, 70)
TARGET = QColor(230, 30, 60)
SKETCH = QColor(20, 160, 90)
PICK_RADIUS_PX = 14.0  # screen pixels (times PhotoView.ui_scale)
HANDLE_PX = 4.5  # a body point's handle radius, screen pixels (times ui_scale)
MINOR_HANDLE_PX = 3.2  # hands, toes, head top
MINOR_POINTS = ("head_top", "left_toe", "right_toe", "left_hand", "right_hand")

TOOLS = ("drag", "distance", "direction", "pin", "limb", "spine")
#: What the photo view shows and says before a photo is open
NO_PHOTO = "Open a photo to pose its figure:\nFile > Open photos\u2026 (Ctrl+O)"


SELECTED = QColor(245, 184, 0)  # the selected joint's ring (as in the 3D view)
SELECTED_RING_PX = 11.0


def side_colour(name: str) -> QColor:
    """Left red, right blue, centre grey (also for CMU joint names)."""
    if name.startswith("left") or (name.startswith("l") and not name.startswith("lower")):
        return LEFT
    if name.startswith("right") or (name.startswith("r") and name != "root"):
        return RIGHT
    return CENTRE


class PhotoView(QGraphicsView):
    """Shows the photo; the active tool decides what a click or a drag does."""

    #: (message) for the status bar, e.g. what the next click of a tool does
    hint = Signal(str)
    #: (exception) an edit the model refused; the window shows it
    failed = Signal(object)
    #: (landmark a, landmark b) the distance tool wants a value; the window asks
    distance_requested = Signal(str, str)
    #: (stroke) a limb stroke far from every limb with no limb chosen; the window asks
    limb_unknown = Signal(object)
    #: a photo was opened, or the last one closed (photo_open tells which)
    photo_changed = Signal()

    def __init__(self, posing: Posing, parent=None) -> None:
        super().__init__(parent)
        self.overlay_paints = 0  # how often the overlay was drawn on screen
        self.setScene(QGraphicsScene(self))
        self.setRenderHints(QPainter.Antialiasing | QPainter.SmoothPixmapTransform)
        self.setTransformationAnchor(QGraphicsView.AnchorUnderMouse)
        self.setDragMode(QGraphicsView.NoDrag)
        self.setBackgroundBrush(QBrush(QColor(45, 45, 48)))
        self.setMouseTracking(True)
        self._pixmap = QGraphicsPixmapItem()
        # the photo scaled to the screen once per zoom, not at every repaint: a drag
        # repaints at each mouse move, and smooth-scaling a 1280 px photo each time was
        # a third of the GUI thread's time per move (bench drag --window)
        self._pixmap.setCacheMode(QGraphicsItem.DeviceCoordinateCache)
        self.scene().addItem(self._pixmap)
        #: a photo is open (False: the canvas before one is, where no figure is drawn
        #: nor grabbed, an invitation to open one instead; see clear_photo)
        self.photo_open = False
        self.tool = "drag"
        #: the limb the Sketch limb tool draws (None: guessed from the pose)
        self.limb: str | None = None
        self.posing = posing
        self._stroke: list[tuple[float, float]] = []
        self._first: str | None = None  # the distance tool's first point
        self._direction: tuple[str, QPointF] | None = None
        self._hover: str | None = None
        self._ui_scale: float | None = None  # None: from the screen (tests set it)
        self._panning: QPointF | None = None
        #: the whole photo is kept in view as the view is resized (a photo opened before
        #: the window was shown was fitted to the view's size then, not its size on the
        #: screen); the user's zoom (wheel) or pan ends it, a fit (Ctrl+0) starts it again
        self._fitted = True
        #: (posing, pixel) for each mouse move of a drag: solved here (Posing.drag_to),
        #: or the window's DragSolver.move, which solves it in its process
        self.drag_move: Callable[[Posing, tuple[float, float]], object] = Posing.drag_to
        self.set_posing(posing)

    # ------------------------------------------------------------------ model
    def set_posing(self, posing: Posing) -> None:
        switch_model(getattr(self, "posing", None), posing, self._model_changed)
        self.posing = posing
        cam = posing.camera
        self.scene().setSceneRect(QRectF(0, 0, cam.width, cam.height))
        if self._pixmap.pixmap().isNull() or (
            self._pixmap.pixmap().width(),
            self._pixmap.pixmap().height(),
        ) != (cam.width, cam.height):
            blank = QPixmap(cam.width, cam.height)
            blank.fill(QColor(225, 225, 222))
            self._pixmap.setPixmap(blank)
        self.viewport().update()

    def set_photo(self, image: QImage | None) -> None:
        """The open photo under the overlay (None: its image is missing, a blank canvas
        of the camera's size under the pose and clicks, which stay in view)."""
        self.photo_open = True
        self._set_pixmap(image)
        self.photo_changed.emit()

    def clear_photo(self) -> None:
        """No photo open: the canvas shows how to open one, and no figure."""
        self.photo_open = False
        self._set_pixmap(None)
        self.photo_changed.emit()

    def _set_pixmap(self, image: QImage | None) -> None:
        cam = self.posing.camera
        if image is None or image.isNull():
            pm = QPixmap(cam.width, cam.height)
            pm.fill(QColor(225, 225, 222))
        else:
            pm = QPixmap.fromImage(image)
        self._pixmap.setPixmap(pm)
        self.scene().setSceneRect(QRectF(0, 0, pm.width(), pm.height()))
        self.fit()

    def fit(self) -> None:
        self.fitInView(self.scene().sceneRect(), Qt.KeepAspectRatio)
        self._fitted = True

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        # the empty canvas stays whole, under its invitation; a photo too until the user
        # zoomed or panned it
        if not self.photo_open or self._fitted:
            self.fit()

    def _model_changed(self, kind: Change) -> None:
        self.viewport().update()

    def set_tool(self, tool: str) -> None:
        if tool not in TOOLS:
            raise ValueError(f"unknown tool {tool!r} (known: {', '.join(TOOLS)})")
        self.tool = tool
        self._first = None
        self._direction = None
        self._stroke = []
        self.hint.emit(TOOL_HINTS[tool])
        self.viewport().update()

    # ------------------------------------------------------------------ input
    def scene_radius(self) -> float:
        return PICK_RADIUS_PX * self.ui_scale() / max(self.transform().m11(), 1e-6)

    def _name(self, point: str) -> str:
        """A body point's name, as everywhere (:func:`core.body.names.point_name`)."""
        return point_name(self.posing.character, point)

    def _pick(self, pos: QPointF) -> str | None:
        return self.posing.pick((pos.x(), pos.y()), self.scene_radius())

    def _guard(self, fn: Callable[[], object]) -> None:
        try:
            fn()
        except Exception as exc:  # the model refused: show it, keep the user's work
            self.failed.emit(exc)
        self.viewport().update()

    def mousePressEvent(self, event) -> None:
        if not self.photo_open:
            self.hint.emit(NO_PHOTO)
            return
        pos = self.mapToScene(event.position().toPoint())
        if event.button() == Qt.MiddleButton or (
            event.button() == Qt.LeftButton and event.modifiers() & Qt.AltModifier
        ):
            self._panning = event.position()
            self._fitted = False
            return
        name = self._pick(pos)
        click = self.posing.pick_click((pos.x(), pos.y()), self.scene_radius())
        if self.tool != "drag" and event.button() != Qt.RightButton:
            click = None  # only dragging and the menu act on a detector's offset click
        if name and click:  # both under the mouse: the nearer one
            here = np.array([pos.x(), pos.y()])
            to_click = np.linalg.norm(np.asarray(self.posing.cset[click].target) - here)
            places = [self.posing.landmark_pixels()[name]]  # where pick found it: the
            own = self.posing.constraint_on(name)  # point, or its click's target
            if own is not None:
                places.append(np.asarray(self.posing.cset[own].target))
            to_name = min(np.linalg.norm(q - here) for q in places)
            if to_click < to_name:
                name = None
            else:
                click = None
        if event.button() == Qt.RightButton and (name or click):
            cb = getattr(self, "on_landmark_menu", None)
            if cb:
                cb(name, event.globalPosition().toPoint(), click)
            return
        if event.button() != Qt.LeftButton:
            return super().mousePressEvent(event)
        if self.tool == "drag" and click and not name:  # a detector's neck or nose
            self._guard(lambda: self.posing.begin_drag(click=click))
        elif self.tool == "drag" and name:
            self._guard(lambda: self.posing.begin_drag(name))
        elif self.tool == "pin" and name:
            self._guard(lambda: self.posing.pin(name))
        elif self.tool == "distance" and name:
            if self._first is None:
                self._first = name
                self.hint.emit(f"distance from the {self._name(name)}: click the second body point")
            else:
                a, self._first = self._first, None
                if a != name:
                    self.distance_requested.emit(a, name)
        elif self.tool == "direction" and name:
            why = name in NEXT_LANDMARK and never_met(
                self.posing.character, Orientation2D(a=name, b=NEXT_LANDMARK[name])
            )
            if why:  # said at once, not after the drag
                self.failed.emit(
                    ConstraintError(f"no direction from the {self._name(name)}: {why}")
                )
            elif name in NEXT_LANDMARK:
                self._direction = (name, pos)
            else:
                self.hint.emit(
                    f"the {self._name(name)} starts no bone: press on a joint and drag along it"
                )
        elif self.tool in ("limb", "spine"):
            self._stroke = [(pos.x(), pos.y())]
        self.viewport().update()

    def mouseMoveEvent(self, event) -> None:
        pos = self.mapToScene(event.position().toPoint())
        if self._panning is not None:
            d = event.position() - self._panning
            self._panning = event.position()
            self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() - int(d.x()))
            self.verticalScrollBar().setValue(self.verticalScrollBar().value() - int(d.y()))
            return
        if self.posing.dragging:
            self._guard(lambda: self.drag_move(self.posing, (pos.x(), pos.y())))
        elif self._stroke:
            self._stroke.append((pos.x(), pos.y()))
        elif event.buttons() == Qt.NoButton and self.photo_open:  # hovering (not a press)
            hover = self._pick(pos)
            if hover != self._hover:
                self._hover = hover
                if hover is not None:  # the name on hover: drawn beside it, and said
                    self.hint.emit(f"{self._name(hover)}: {TOOL_VERBS.get(self.tool, '')}")
        self.viewport().update()

    def mouseReleaseEvent(self, event) -> None:
        pos = self.mapToScene(event.position().toPoint())
        if self._panning is not None:
            self._panning = None
            return
        if self.posing.dragging:
            self._guard(self.posing.end_drag)
            if self.posing.reach_note:  # the mouse went past what the limb reaches
                self.hint.emit(self.posing.reach_note)
            self.drag_finished()
        elif self._direction is not None:
            name, start = self._direction
            self._direction = None
            if np.hypot(pos.x() - start.x(), pos.y() - start.y()) > 3:
                self._guard(
                    lambda: self.posing.add_direction(
                        name, (start.x(), start.y()), (pos.x(), pos.y())
                    )
                )
                self.drag_finished()
        elif self._stroke:
            stroke, self._stroke = self._stroke, []
            if len(stroke) >= 3:
                if self.tool == "limb" and self.limb is None and not self.posing.guess_limb(stroke):
                    self.limb_unknown.emit(stroke)  # far from every limb: the window asks
                    return
                if self.tool == "limb":
                    self._guard(lambda: self.posing.sketch_limb(stroke, self.limb))
                else:
                    self._guard(lambda: self.posing.sketch_spine(stroke))
                self.drag_finished()
        self.viewport().update()

    #: called after an edit finished (the window starts the thorough search)
    def drag_finished(self) -> None:
        cb = getattr(self, "on_edit_finished", None)
        if cb:
            cb()

    def wheelEvent(self, event) -> None:
        f = 1.0015 ** event.angleDelta().y()
        self.scale(f, f)
        self._fitted = False

    # ------------------------------------------------------------------ painting
    def ui_scale(self) -> float:
        """Handles and lines in logical pixels times this: the screen's logical DPI over
        96 (Qt maps logical pixels to device pixels by the device pixel ratio, so a
        handle is the same size on a high-DPI screen as on a plain one)."""
        if self._ui_scale is not None:
            return self._ui_scale
        return max(1.0, self.logicalDpiX() / 96.0)

    def handle_radius(self, name: str) -> float:
        """A body point's handle radius in screen pixels: the 14 joints a person
        clicks, smaller for the hands, toes and head top (grabbed as well)."""
        r = HANDLE_PX if name not in MINOR_POINTS else MINOR_HANDLE_PX
        return r * self.ui_scale() * (1.4 if name == self._hover else 1.0)

    def handles(self) -> dict[str, np.ndarray]:
        """Every body point drawn with a handle (all the landmarks: every point that
        can be grabbed), at its pixel for the pose on screen."""
        return self.posing.landmark_pixels()

    def render_picture(self) -> QImage:
        """The photo with the overlay drawn on it, at the photo's own resolution (File
        > Save picture…); lines and handles sized for a photo seen whole."""
        pm = self._pixmap.pixmap()
        img = QImage(pm.size(), QImage.Format_RGB32)
        img.fill(QColor(225, 225, 222))
        painter = QPainter(img)
        painter.drawPixmap(0, 0, pm)
        if self.photo_open:
            self.paint_overlay(painter, max(1.0, max(pm.width(), pm.height()) / 900.0))
        painter.end()
        return img

    def drawForeground(self, painter: QPainter, rect) -> None:
        if not self.photo_open:  # no figure on an empty canvas: what to do instead
            painter.save()
            painter.resetTransform()
            painter.setPen(QColor(90, 90, 90))
            painter.drawText(self.viewport().rect(), Qt.AlignCenter | Qt.TextWordWrap, NO_PHOTO)
            painter.restore()
            return
        self.overlay_paints += 1  # counted: bench drag --window checks each move is drawn
        s = 1.0 / max(self.transform().m11(), 1e-6)  # one screen pixel in scene units
        self.paint_overlay(painter, s * self.ui_scale(), hover=self._hover)

    def paint_overlay(self, painter: QPainter, s: float, hover: str | None = None) -> None:
        """The skeleton, the handles, the clicks and the other constraints, with ``s``
        scene units per (scaled) screen pixel: the view draws at its zoom, Save picture
        at the photo's resolution.  Every line and handle has a dark and a light edge
        so it shows on any photo (a blue bone on a blue costume, a dark room)."""
        p = self.posing
        px = self.handles()
        J = p.camera.project(p.joint_positions())
        ch = p.character
        painter.setRenderHint(QPainter.Antialiasing, True)
        # alternatives, faint and thin (no outline: they must not compete); not while
        # dragging: they are of the constraints before the drag (a search follows it)
        if len(p.hypotheses) > 1 and p.dragging is None:
            for i, h in enumerate(p.hypotheses):
                if i == p.hypothesis_index:
                    continue
                Jh = p.camera.project(p.joint_positions(h.x))
                self._bones(painter, ch, Jh, 1.5 * s, alpha=80, outline=False)
        self._bones(painter, ch, J, 3.0 * s)
        self._constraints(painter, px, s)
        clicked = {c.point for c in p.clicks() if isinstance(c.point, str)}
        pinned = {c.point for c in p.cset if isinstance(c, Fixed) and isinstance(c.point, str)}
        for name, uv in px.items():
            if not np.all(np.isfinite(uv)):
                continue
            base = HANDLE_PX if name not in MINOR_POINTS else MINOR_HANDLE_PX
            r = base * s * (1.4 if name == hover else 1.0)
            col = side_colour(name)
            c = QPointF(*uv)
            if name in clicked:  # a ring in the point's own colour: clicked
                _halo_circle(painter, c, r + 3.0 * s, QPen(col, 2.2 * s), s)
            painter.setPen(QPen(QColor(20, 20, 20, 220), 1.0 * s))
            painter.setBrush(QBrush(col))
            painter.drawEllipse(c, r, r)
            painter.setPen(QPen(QColor(255, 255, 255, 230), 0.9 * s))
            painter.setBrush(Qt.NoBrush)
            painter.drawEllipse(c, r - 0.9 * s, r - 0.9 * s)
            if name in pinned:
                q = QRectF(uv[0] - 7 * s, uv[1] - 7 * s, 14 * s, 14 * s)
                painter.setPen(QPen(QColor(255, 255, 255, 220), 3.0 * s))
                painter.drawRect(q)
                painter.setPen(QPen(QColor(20, 20, 20), 1.5 * s))
                painter.drawRect(q)
        if self._stroke:
            path = QPainterPath(QPointF(*self._stroke[0]))
            for q in self._stroke[1:]:
                path.lineTo(QPointF(*q))
            _halo_path(painter, path, QPen(SKETCH, 2.5 * s), s)
        if self._first is not None and self._first in px:
            painter.setPen(QPen(TARGET, 2 * s, Qt.DashLine))
            painter.setBrush(Qt.NoBrush)
            painter.drawEllipse(QPointF(*px[self._first]), 9 * s, 9 * s)
        ring = self.selection_ring()
        if ring is not None:  # the selected joint (the arrow keys turn it)
            painter.setBrush(Qt.NoBrush)
            painter.setPen(QPen(SELECTED, 2.5 * s))
            painter.drawEllipse(QPointF(*ring), SELECTED_RING_PX * s, SELECTED_RING_PX * s)
        if hover is not None and hover in px:
            self._label(painter, px[hover], self._name(hover), s)

    def selection_ring(self) -> np.ndarray | None:
        """Where the ring around the selected joint is drawn (photo pixels), or None.
        Part of the overlay, not an item of its own: an item moving at every drag step
        repainted the photo a second time per mouse move."""
        p = self.posing
        if p.selected is None:
            return None
        j = p.character.joint_index(p.selected)
        return p.camera.project(p.joint_positions()[j])

    def _label(self, painter: QPainter, uv, text: str, s: float) -> None:
        """A point's name beside it, white on a dark rounded box (readable anywhere)."""
        font = painter.font()
        font.setPointSizeF(max(1.0, 9.0 * s * 96.0 / max(self.logicalDpiY(), 1)))
        painter.setFont(font)
        fm = painter.fontMetrics()
        w, h = fm.horizontalAdvance(text), fm.height()
        box = QRectF(uv[0] + 10 * s, uv[1] - h - 6 * s, w + 8 * s, h + 4 * s)
        painter.setPen(Qt.NoPen)
        painter.setBrush(QBrush(QColor(20, 20, 20, 200)))
        painter.drawRoundedRect(box, 3 * s, 3 * s)
        painter.setPen(QPen(Qt.white))
        painter.drawText(box, Qt.AlignCenter, text)

    def _bones(
        self, painter: QPainter, ch, J: np.ndarray, width: float, alpha: int = 255, outline=True
    ) -> None:
        finite = np.isfinite(J).all(axis=1)
        by_colour: dict[int, list[QLineF]] = {}  # one drawLines per colour, not per bone
        every: list[QLineF] = []
        for j, jt in enumerate(ch.joints):
            if jt.parent >= 0 and finite[j] and finite[jt.parent]:
                a, b = J[jt.parent], J[j]
                line = QLineF(a[0], a[1], b[0], b[1])
                every.append(line)
                by_colour.setdefault(QColor(side_colour(jt.name)).rgb(), []).append(line)
        if outline:  # a light halo, then a dark edge (1.5 px a side), under every bone
            px = width / 3.0  # one (scaled) screen pixel: bones are 3 wide
            for colour, extra in ((QColor(255, 255, 255, 120), 5.0), (QColor(0, 0, 0, 200), 3.0)):
                painter.setPen(QPen(colour, width + extra * px, Qt.SolidLine, Qt.RoundCap))
                painter.drawLines(every)
        for rgb, lines in by_colour.items():
            col = QColor.fromRgb(rgb)
            col.setAlpha(alpha)
            painter.setPen(QPen(col, width, Qt.SolidLine, Qt.RoundCap))
            painter.drawLines(lines)

    def _constraints(self, painter: QPainter, px: dict, s: float) -> None:
        p = self.posing
        for sketch in p.cset.sketches:
            stroke = sketch.get("stroke") or []
            if len(stroke) >= 2:
                path = QPainterPath(QPointF(*stroke[0]))
                for q in stroke[1:]:
                    path.lineTo(QPointF(*q))
                _halo_path(painter, path, QPen(SKETCH, 2.0 * s), s)
        clicks = {id(c) for c in p.clicks()}
        for c in p.cset.enabled():
            if id(c) in clicks:
                name = c.point if isinstance(c.point, str) else ""
                col = side_colour(name) if name in px else TARGET
                t = QPointF(*c.target)
                here = px.get(c.point) if isinstance(c.point, str) else p.point_pixel(c.point)
                if here is not None:
                    painter.setPen(QPen(QColor(0, 0, 0, 160), 2.6 * s))
                    painter.drawLine(QPointF(*here), t)
                    painter.setPen(QPen(col, 1.4 * s, Qt.DashLine))
                    painter.drawLine(QPointF(*here), t)
                for pen in (QPen(QColor(0, 0, 0, 200), 4.0 * s), QPen(col, 2.0 * s)):
                    painter.setPen(pen)
                    painter.drawLine(t + QPointF(-6 * s, 0), t + QPointF(6 * s, 0))
                    painter.drawLine(t + QPointF(0, -6 * s), t + QPointF(0, 6 * s))
            elif isinstance(c, Distance2D) and isinstance(c.a, str) and isinstance(c.b, str):
                if c.a in px and c.b in px:
                    a, b = QPointF(*px[c.a]), QPointF(*px[c.b])
                    painter.setPen(QPen(QColor(0, 0, 0, 170), 3.6 * s))
                    painter.drawLine(a, b)
                    painter.setPen(QPen(QColor(170, 80, 230), 2 * s, Qt.DotLine))
                    painter.drawLine(a, b)
            elif isinstance(c, Orientation2D) and isinstance(c.a, str) and c.a in px:
                o = QPointF(*px[c.a])
                d = np.asarray(c.direction, dtype=float) * 40 * s
                painter.setPen(QPen(QColor(0, 0, 0, 190), 4.5 * s, Qt.SolidLine, Qt.RoundCap))
                painter.drawLine(o, o + QPointF(*d))
                painter.setPen(QPen(QColor(240, 170, 0), 2.5 * s, Qt.SolidLine, Qt.RoundCap))
                painter.drawLine(o, o + QPointF(*d))
            elif isinstance(c, Point3D) and not isinstance(c, Fixed):
                uv = p.camera.project(np.asarray(c.target))
                _halo_circle(painter, QPointF(*uv), 6 * s, QPen(QColor(0, 170, 170), 2 * s), s)


def _halo_circle(painter: QPainter, c: QPointF, r: float, pen: QPen, s: float) -> None:
    painter.setBrush(Qt.NoBrush)
    painter.setPen(QPen(QColor(0, 0, 0, 190), pen.widthF() + 2.0 * s))
    painter.drawEllipse(c, r, r)
    painter.setPen(pen)
    painter.drawEllipse(c, r, r)


def _halo_path(painter: QPainter, path: QPainterPath, pen: QPen, s: float) -> None:
    painter.setBrush(Qt.NoBrush)  # a curved stroke is a line, not a filled shape
    painter.setPen(QPen(QColor(0, 0, 0, 170), pen.widthF() + 2.0 * s))
    painter.drawPath(path)
    painter.setPen(pen)
    painter.drawPath(path)


TOOL_HINTS = {
    "drag": "Drag a body point to where it is in the photo (the pose follows); Alt+drag or the middle button pans, the wheel zooms",
    "distance": "Click two body points to keep the distance between them",
    "direction": "Press on a joint and drag along its bone in the photo to give the bone's direction",
    "pin": "Click a body point to pin it where it is in 3D",
    "limb": "Draw an arm or a leg, from either end; keys 1-4 choose the limb (left arm, right arm, left leg, right leg), else it is guessed from the pose",
    "spine": "Draw the spine from the pelvis up to the neck",
}

#: what pressing a body point does with each tool (said when hovering one)
TOOL_VERBS = {
    "drag": "drag it to where it is in the photo; right-click for more",
    "distance": "click it, then the second point",
    "direction": "press and drag along its bone",
    "pin": "click to pin it in 3D",
    "limb": "draw the limb from here",
    "spine": "draw the spine from the pelvis",
}

#: what the mouse does beyond the tools (Help > Keyboard shortcuts lists these)
MOUSE_HINTS = (
    ("photo: right-click a body point", "remove its click, change its sigma, pin or unpin it"),
    ("photo: Alt+drag or middle button", "pan"),
    ("photo: wheel", "zoom"),
    ("photo: Ctrl+click a body point", "select its joint to turn (a press also drags it)"),
    ("3D view: left drag", "orbit"),
    ("3D view: click a joint", "select it to turn (arrows, [ ], comma / period; Esc lets go)"),
    ("3D view: Ctrl+drag", "turn the selected joint"),
    ("3D view: right drag or Shift+drag", "pan"),
    ("3D view: wheel / double-click", "zoom / back to the home view, framed"),
    ("lists: right-click", "what can be done with the photo or constraint"),
    ("alternatives' thumbnails: click", "take that pose (as Tab / Shift+Tab do)"),
)

__all__ = ["PhotoView", "TOOLS", "TOOL_HINTS", "MOUSE_HINTS", "LANDMARKS"]
