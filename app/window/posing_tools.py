"""The 3D side of the main window, added onto it by one call (:func:`install`):

* the photo and the 3D view share the window equally (a splitter);
* the alternatives' thumbnails under the 3D view (:mod:`app.window.alternatives`);
* View > View through the photo camera (V): the character rendered in the photo's
  camera over the photo (:mod:`app.window.camera_view`);
* direct posing: a joint is selected by a click in the 3D view or on the photo (a
  press on a body point selects it and drags it as before; Ctrl+click only selects),
  and turned with the keys of Pose > Turn the selected joint (arrows, [ ], comma and
  period: :data:`TURNS`; Esc lets go) or Ctrl+drag in the 3D view; each turn is an
  ``orientation3d`` constraint the solver keeps (:meth:`core.annotate.posing.Posing.rotate_joint`);
* Edit > Mirror pose, Mirror this limb, Swap left/right clicks (:mod:`core.body.mirror`).

Kept out of ``app/window/main_window.py`` so the window's file stays the window's: this module
adds widgets and menu actions to it and forwards them to the models (``core``), every
action a ``QAction`` in a menu.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PySide6.QtCore import QEvent, QObject, Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QSplitter, QVBoxLayout, QWidget

from app.window.alternatives import AlternativesStrip
from app.window.camera_view import CameraView
from core.annotate.joints import joint_label
from core.body import kinematics as K
from core.body.names import words
from core.errors import PosetraceError

#: degrees per key press
TURN_STEP = 5.0
#: (action key, menu text, shortcut, axis name, sign): axes of View3D.turn_axes, or
#: "bone" (the joint's own bone: a twist)
TURNS = (
    ("turn_left", "Turn left", "Left", "up", -1.0),
    ("turn_right", "Turn right", "Right", "up", 1.0),
    ("turn_up", "Turn up", "Up", "right", -1.0),
    ("turn_down", "Turn down", "Down", "right", 1.0),
    ("turn_ccw", "Turn counter-clockwise (in the view)", "[", "toward", 1.0),
    ("turn_cw", "Turn clockwise (in the view)", "]", "toward", -1.0),
    ("twist_in", "Twist about the bone", ",", "bone", -1.0),
    ("twist_out", "Twist the other way", ".", "bone", 1.0),
)
SEARCH_DELAY_MS = 400  # the thorough search after the last turn of a run of key presses


class _EqualSplit(QObject):
    """Gives the splitter's panes equal widths once it has a width (at construction it
    has none, and Qt would size the panes by their size hints); afterwards the equal
    stretch factors keep them equal as the window is resized, and a user's drag of the
    handle is theirs."""

    def __init__(self, split: QSplitter) -> None:
        super().__init__(split)
        self.split = split
        for i in range(split.count()):
            split.setStretchFactor(i, 1)
        split.installEventFilter(self)

    def eventFilter(self, obj, event) -> bool:
        if event.type() == QEvent.Resize and self.split.width() > 0:
            n = self.split.count()
            self.split.setSizes([self.split.width() // n] * n)
            self.split.removeEventFilter(self)
        return False


class PosingTools(QObject):
    """What :func:`install` adds, kept on the window as ``window.posing_tools``."""

    def __init__(self, window: Any) -> None:
        super().__init__(window)
        self.window = window
        view = window.view3d
        split = window.centralWidget()
        # the right pane: the 3D view over the alternatives' thumbnails
        self.strip = AlternativesStrip(window.posing, lambda: view.orbit)
        panel = QWidget()
        lay = QVBoxLayout(panel)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(0)
        if isinstance(split, QSplitter) and split.indexOf(view) >= 0:
            split.replaceWidget(split.indexOf(view), panel)
        lay.addWidget(view, 1)
        lay.addWidget(self.strip)
        view.show()
        self.panel = panel
        if isinstance(split, QSplitter):
            self._equal = _EqualSplit(split)
        self.camera_view = CameraView(window.photo, window.posing)
        self._search = QTimer(self)
        self._search.setSingleShot(True)
        self._search.setInterval(SEARCH_DELAY_MS)
        self._search.timeout.connect(window.searches.start)
        view.model_switched.connect(self._switched)
        view.turned.connect(self.strip.view_turned)
        view.on_edit_finished = window.searches.start
        self.strip.chosen.connect(self.choose)
        window.photo.viewport().installEventFilter(self)
        self._build_actions()
        self._switched(window.posing)

    def release_renderers(self) -> None:
        """The thumbnails' and the camera view's GL contexts (the window closes)."""
        self.strip.close_renderer()
        self.camera_view.close()

    # ------------------------------------------------------------------ menus
    def _menu(self, title: str):
        """The window's menu of that title (``&Edit``), made if it has none."""
        bar = self.window.menuBar()
        for a in bar.actions():
            if a.menu() is not None and a.text().replace("&", "") == title.replace("&", ""):
                return a.menu()
        return bar.addMenu(title)

    def _action(
        self, key: str, text: str, slot, shortcut=None, tip=None, checkable=False, local=False
    ):
        """A menu action; ``local``: its key works while the photo or the 3D view has the
        focus (the arrows stay the lists' and the table's elsewhere)."""
        a = QAction(text, self.window)
        if local:
            a.setShortcutContext(Qt.WidgetWithChildrenShortcut)
            for w in (self.window.photo, self.panel):
                w.addAction(a)
        a.setObjectName(key)
        if shortcut:
            a.setShortcut(QKeySequence(shortcut))
        a.setToolTip(tip or text)
        a.setStatusTip(tip or text)
        a.setCheckable(checkable)
        a.triggered.connect(slot)
        self.actions[key] = a
        return a

    def _build_actions(self) -> None:
        self.actions: dict[str, QAction] = {}
        view = self._menu("&View")
        view.addAction(
            self._action(
                "camera_view",
                "View through the photo camera",
                lambda checked=False: self.set_camera_view(checked),
                "V",
                "the 3D character drawn in the photo's camera over the photo, half "
                "transparent: where the fit is right and where it is not",
                checkable=True,
            )
        )
        edit = self._menu("&Edit")
        edit.addSeparator()
        edit.addAction(
            self._action(
                "mirror_pose",
                "Mirror pose",
                lambda checked=False: self.mirror_pose(),
                "Ctrl+M",
                "left <-> right in the character's own frame; the photo's clicks are "
                "switched off (tick them to fit the photo again)",
            )
        )
        edit.addAction(
            self._action(
                "mirror_limb",
                "Mirror this limb",
                lambda checked=False: self.mirror_limb(),
                "Ctrl+Shift+M",
                "pose the other arm or leg as the selected joint's limb is, mirrored",
            )
        )
        edit.addAction(
            self._action(
                "swap_sides",
                "Swap left/right clicks",
                lambda checked=False: self.swap_sides(),
                None,
                "every click goes to the other side's body point at the same place "
                "(an annotator's side swap, a person seen from behind)",
            )
        )
        pose = self._menu("&Pose")
        turn = pose.addMenu("Turn the selected joint")
        for key, text, shortcut, axis, sign in TURNS:
            turn.addAction(
                self._action(
                    key,
                    text,
                    lambda checked=False, a=axis, s=sign: self.turn(a, s * TURN_STEP),
                    shortcut,
                    f"{text}: {TURN_STEP:g} degrees, kept as a constraint",
                    local=True,
                )
            )
        turn.addSeparator()
        turn.addAction(
            self._action(
                "deselect",
                "Let go of the joint",
                lambda checked=False: self.deselect(),
                "Esc",
                local=True,
            )
        )

    # ------------------------------------------------------------------ model wiring
    def _switched(self, posing) -> None:
        self.camera_view.set_posing(posing)
        self.strip.set_posing(posing)

    # ------------------------------------------------------------------ actions
    def _status(self, text: str, ms: int = 8000) -> None:
        self.window.statusBar().showMessage(text, ms)

    def set_camera_view(self, on: bool) -> None:
        self.actions["camera_view"].setChecked(bool(on))
        self.camera_view.set_enabled(on)
        if on and self.camera_view.failed:
            self._status(
                f"View through the photo camera: OpenGL unavailable ({self.camera_view.failed})"
            )
        else:
            self._status(
                "the character through the photo's camera, over the photo (V hides it)"
                if on
                else "camera view off (V shows it)"
            )

    def turn(self, axis: str, degrees: float) -> None:
        p = self.window.posing
        if p.selected is None:
            self._status(
                "select a joint first: click it in the 3D view, or Ctrl+click it on the photo"
            )
            return
        if axis == "bone":
            ch = p.character
            j = ch.joint_index(p.selected)
            _, W = K.world_transforms(ch, p.x)
            bone = ch.joints[j].bone if np.linalg.norm(ch.joints[j].bone) > 1e-9 else (0, 1, 0)
            direction = W[j] @ np.asarray(bone, dtype=float)
        else:
            direction = self.window.view3d.turn_axes()[axis]
        try:
            p.rotate_joint(direction, degrees)
        except PosetraceError as exc:
            self.window.show_error(exc)
            return
        self._status(
            f"turned the {joint_label(p.character, p.selected)} {degrees:+g} degrees", 3000
        )
        self._search.start()  # the thorough search once the keys rest

    def deselect(self) -> None:
        self.window.posing.select_joint(None)
        self._status("no joint selected", 3000)

    def mirror_pose(self) -> None:
        p = self.window.posing
        try:
            n = p.mirror_pose()
        except PosetraceError as exc:
            self.window.show_error(exc)
            return
        self._status(
            "mirrored"
            + (
                f"; its {n} constraint(s) moved with the figure: the clicks now mark the "
                "mirrored figure, not the person in the photo (Undo takes it back; Edit > "
                "Swap left/right clicks fixes an annotator's side swap instead)"
                if n
                else ""
            ),
            12000,
        )
        self.window.searches.start()  # the alternatives of the mirrored pose

    def mirror_limb(self) -> None:
        p = self.window.posing
        try:
            dest = p.mirror_limb()
        except PosetraceError as exc:
            self.window.show_error(exc)
            return
        self._status(f"the {words(dest)} is posed as its mirror image (Undo takes it back)")
        self.window.searches.start()

    def swap_sides(self) -> None:
        p = self.window.posing
        try:
            n = p.swap_sides()
        except PosetraceError as exc:
            self.window.show_error(exc)
            return
        if n:
            self._status(
                f"{n} click(s) and lines moved to the other side; solved again (Undo takes it back)"
            )
            self.window.searches.start()
        else:
            self._status("no click with a side to swap (only the head, neck or pelvis are clicked)")

    def choose(self, i: int) -> None:
        try:
            self.window.posing.choose_hypothesis(i)
        except PosetraceError as exc:
            self.window.show_error(exc)

    # ------------------------------------------------------------------ photo input
    def eventFilter(self, obj, event) -> bool:
        """A press on a body point of the photo selects its joint (and the photo view
        drags it as before); Ctrl+press only selects."""
        if event.type() != QEvent.MouseButtonPress or event.button() != Qt.LeftButton:
            return False
        photo = self.window.photo
        if event.modifiers() & Qt.AltModifier:
            return False  # panning
        pos = photo.mapToScene(event.position().toPoint())
        from app.window.photo_view import PICK_RADIUS_PX

        radius = PICK_RADIUS_PX / max(photo.transform().m11(), 1e-6)
        name = self.window.posing.pick((pos.x(), pos.y()), radius)
        ctrl = bool(event.modifiers() & Qt.ControlModifier)
        if name is not None:
            try:
                joint = self.window.posing.select_joint(name)
                self._status(
                    f"selected the {joint_label(self.window.posing.character, joint)}: the arrow keys turn it",
                    4000,
                )
            except PosetraceError:
                pass
        elif ctrl:
            self.window.posing.select_joint(None)
        return ctrl  # Ctrl+click: selecting only, no drag


def install(window: Any) -> PosingTools:
    """Add the 3D view's tools to ``window`` (an ``app.window.main_window.MainWindow`` whose
    central widget is the photo | 3D view splitter); returns them."""
    window.posing_tools = PosingTools(window)
    return window.posing_tools
