"""The alternatives' thumbnails: the depth search's other poses (``Posing.hypotheses``)
as small pictures in a strip under the 3D view, the one on screen highlighted; a click
picks one (as Tab / Shift+Tab cycle them). They are shown here, not as ghosts over the
pose, so the pose being worked on stays readable.

Each thumbnail is the mannequin seen from the 3D view's direction (depth differences,
invisible from the photo's camera, show from the side; the view's home direction is
three-quarters off the figure's front) and drawn as the view draws it (the head
see-through, ``app.window.view3d.HEAD_ALPHA``), framed on its own; they are
rendered when the alternatives change or the view is turned, never during a drag (an
edit clears the alternatives until the next search).
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QIcon, QImage, QPixmap
from PySide6.QtWidgets import (
    QButtonGroup,
    QFrame,
    QHBoxLayout,
    QLabel,
    QScrollArea,
    QToolButton,
    QWidget,
)

from app.window.view3d import HEAD_ALPHA
from app.workers.render_service import render_service
from core.annotate.changes import Change
from core.annotate.posing import Posing
from core.geometry.camera import OrbitCamera
from core.util.events import switch_model

THUMB = QSize(96, 120)
HIGHLIGHT = "#f5b800"


class AlternativesStrip(QWidget):
    """A row of thumbnails, one per alternative pose (empty, of the same height, while
    there are none: the 3D view above does not jump when they come and go)."""

    #: (index) the user picked an alternative
    chosen = Signal(int)
    #: (message) for the status bar
    hint = Signal(str)

    def __init__(self, posing: Posing, orbit=lambda: OrbitCamera(), parent=None) -> None:
        super().__init__(parent)
        self._orbit = orbit
        self._renderer = None
        self._key = None
        self.failed: str | None = None
        lay = QHBoxLayout(self)
        lay.setContentsMargins(4, 2, 4, 2)
        lay.setSpacing(4)
        self._label = QLabel("Alternatives:")
        self._label.setWordWrap(True)
        self._label.setMaximumWidth(150)
        lay.addWidget(self._label)
        # the thumbnails scroll sideways: however many there are, the strip asks for
        # no width (the 3D view and the photo keep sharing the window equally)
        self._scroll = QScrollArea(self)
        self._scroll.setFrameShape(QFrame.NoFrame)
        self._scroll.setWidgetResizable(True)
        self._scroll.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        inner = QWidget()
        self._row = QHBoxLayout(inner)
        self._row.setContentsMargins(0, 0, 0, 0)
        self._row.setSpacing(4)
        self._row.addStretch(1)
        self._scroll.setWidget(inner)
        lay.addWidget(self._scroll, 1)
        self._group = QButtonGroup(self)
        self._group.setExclusive(True)
        self._group.idClicked.connect(self._clicked)
        self.buttons: list[QToolButton] = []
        self.setFixedHeight(THUMB.height() + 48)
        self.setMinimumWidth(0)
        self.posing: Posing | None = None
        self.set_posing(posing)

    def set_posing(self, posing: Posing) -> None:
        switch_model(self.posing, posing, self._changed)
        self.posing = posing
        self.refresh()

    def _changed(self, kind: Change) -> None:
        if kind in (Change.HYPOTHESES, Change.CONSTRAINTS):
            self.refresh()
        elif kind == Change.POSE:
            self._mark()

    def view_turned(self) -> None:
        """The 3D view looks from elsewhere: the thumbnails follow."""
        self._key = None
        self.refresh()

    # ------------------------------------------------------------------ building
    def refresh(self) -> None:
        p = self.posing
        hyps = p.hypotheses if len(p.hypotheses) > 1 else []
        o = self._orbit()
        key = (id(p), tuple(id(h) for h in hyps), round(o.azimuth, 1), round(o.elevation, 1))
        if key == self._key:
            self._mark()
            return
        self._key = key
        for b in self.buttons:  # gone now, not at the next turn of the event loop
            self._group.removeButton(b)
            self._row.removeWidget(b)
            # hidden first: a visible widget taken out of its parent becomes a window
            # of its own for a moment, which took the main window's activation and
            # with it every keyboard shortcut (after Ctrl+M, until the user clicked)
            b.hide()
            b.setParent(None)
            b.deleteLater()
        self.buttons = []
        self._label.setText(
            "Alternatives (click, or Tab):"
            if hyps
            else "Alternatives: none yet (the search offers them after an edit, once 4 or more "
            "points are clicked)"
        )
        for i, h in enumerate(hyps):
            b = QToolButton(self)
            b.setCheckable(True)
            b.setIconSize(THUMB)
            b.setToolButtonStyle(Qt.ToolButtonTextUnderIcon)
            b.setText(f"{i + 1}")
            b.setToolTip(
                f"alternative {i + 1} of {len(hyps)}: energy {h.energy:.4g} (click or Tab)"
            )
            b.setStyleSheet(
                f"QToolButton:checked {{ border: 3px solid {HIGHLIGHT}; border-radius: 4px; }}"
                "QToolButton { border: 3px solid transparent; }"
            )
            icon = self._thumbnail(h.x, o)
            if icon is not None:
                b.setIcon(icon)
            self._group.addButton(b, i)
            self._row.insertWidget(self._row.count() - 1, b)  # before the stretch
            self.buttons.append(b)
        self._mark()

    def _mark(self) -> None:
        p = self.posing
        for i, b in enumerate(self.buttons):
            b.setChecked(i == p.hypothesis_index)

    def _thumbnail(self, x: np.ndarray, orbit: OrbitCamera) -> QIcon | None:
        from app.render.render3d import SkeletonRenderer

        ch = self.posing.character
        try:
            if self._renderer is None:
                self._renderer = SkeletonRenderer(ch, THUMB.width(), THUMB.height())
            elif self._renderer.ch is not ch:
                self._renderer.set_character(ch)
            from core.body import kinematics as K

            P, W = K.world_transforms(ch, x)
            pts = self._renderer.mannequin.vertices(P, W)[0]
            framed = orbit.framing(pts, THUMB.width(), THUMB.height(), margin=0.04)
            r = self._renderer
            # on the render thread, where every GL context of the window is used
            rgb = render_service().call(
                lambda: r.render(x, framed, show_floor=False, head_alpha=HEAD_ALPHA)
            )
            rgb = np.ascontiguousarray(rgb)
        except (RuntimeError, ValueError) as exc:
            self.failed = str(exc)
            return None
        h, w = rgb.shape[:2]
        img = QImage(rgb.data, w, h, 3 * w, QImage.Format_RGB888).copy()
        return QIcon(QPixmap.fromImage(img))

    def _clicked(self, i: int) -> None:
        self.chosen.emit(i)

    def close_renderer(self) -> None:
        r, self._renderer = self._renderer, None
        if r is not None:
            render_service().call(r.close)
