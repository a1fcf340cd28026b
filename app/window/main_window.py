"""The main window: the photo (with the clicks and sketches) beside the live 3D view,
the constraint list, the solver panel, the session's photos.

This module builds the widgets, the actions and the menus, and wires them to the
objects that do the work, each a module of its own:

* :class:`core.annotate.workspace.Workspace`: the session, its open photo and each
  photo's :class:`core.annotate.posing.Posing` (the models; plain Python);
* :class:`app.window.session_controller.SessionController`: the session commands
  (open, save, autosave and recovery, the photo list, Solve all, the exports);
* :class:`app.window.search_scheduler.SearchScheduler`: when the thorough search runs
  and what its answers are for;
* :class:`app.window.edit_commands.EditCommands`: the commands on the open photo's
  pose and constraints, its context menus and the values asked;
* :class:`app.window.pose_feedback.PoseFeedback`: the residuals, the solver panel, the
  energy line, Undo / Redo enabled (the window's one listener of the open Posing);
* :mod:`app.window.posing_tools`, :mod:`app.window.proportions_menu`,
  :mod:`app.window.detect_actions`: the 3D view's tools, the Proportions menu, Detect
  keypoints, each adding its own actions.

Solves while dragging run in a drag process (``app/workers/drag_solver.py``) or on the
GUI thread (warm starts take a few milliseconds, ``posetrace bench solve``); the
thorough search with cold starts and depth flips runs in a separate process
(``app/workers/search_worker.py``) after each edit and is offered to the model, which
drops it if the user has edited since.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QCoreApplication, QSize, Qt
from PySide6.QtGui import (
    QAction,
    QActionGroup,
    QColor,
    QIcon,
    QImage,
    QKeySequence,
)
from PySide6.QtWidgets import (
    QComboBox,
    QDockWidget,
    QFrame,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMenu,
    QPushButton,
    QScrollArea,
    QSplitter,
    QStyle,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from app.window import dialogs, settings
from app.window.constraints_panel import ConstraintsPanel
from app.window.dialog_widgets import screen_area
from app.window.edit_commands import LIMB_KEYS, EditCommands
from app.window.photo_list import PhotoList
from app.window.photo_view import TOOL_HINTS, PhotoView
from app.window.pose_feedback import PoseFeedback
from app.window.posing_tools import install as install_posing_tools
from app.window.search_scheduler import SearchScheduler
from app.window.session_controller import AUTOSAVE_MS, SessionController
from app.window.solver_panel import SolverPanel
from app.window.view3d import View3D
from app.workers.drag_solver import DragSolver
from app.workers.search_worker import SearchWorker
from core.annotate.posing import Posing
from core.annotate.session import Session
from core.annotate.workspace import Workspace
from core.body.skeleton import Character
from core.errors import ConstraintError, PosetraceError

#: the photo's narrowest (the docks give way first)
PHOTO_MIN_WIDTH = 200
#: the constraint list's and the solver panel's narrowest
SIDE_MIN_WIDTH = 220
#: what a tool's key selects (also the Tools menu's order)
TOOL_KEYS = (
    ("drag", "Drag", "D"),
    ("distance", "Distance", "I"),
    ("direction", "Direction", "O"),
    ("pin", "Pin", "P"),
    ("limb", "Sketch limb", "L"),
    ("spine", "Sketch spine", "S"),
)


#: the first line of F1's help and the 3D view's tooltip: turning the view is what a
#: newcomer looks for first (it was the 10th row of the mouse table, under the keys)
ORBIT_HELP = (
    "Turn the 3D view around the figure: drag in it with the left mouse button "
    "(orbit). Right-drag or Shift+drag pans, the wheel zooms, a double-click frames "
    "the figure again."
)


class MainWindow(QMainWindow):
    """posetrace's window (see the module docstring)."""

    def __init__(
        self,
        ch: Character,
        prior: Any,
        session: Session | None = None,
        remember_layout: bool = False,
    ) -> None:
        """``remember_layout``: the window's size and docks are restored from the
        user's settings, and saved there on closing (``posetrace``'s window; a
        benchmark's or a picture tool's window leaves them alone)."""
        super().__init__()
        self.remember_layout = remember_layout
        self.character = ch
        self.prior = prior
        self.workspace = Workspace(ch, prior, session)
        # thorough searches in a worker process (app/workers/search_worker.py: a thread would
        # hold the GIL against the GUI thread); edits' searches and Solve all share it
        self.worker = SearchWorker(ch, prior, self)
        self.searches = SearchScheduler(
            self.worker, lambda: self.workspace.posing, QCoreApplication.processEvents
        )
        self.worker.done.connect(self.searches.answer)
        self.worker.start()
        self.sessions = SessionController(self, self.workspace, self.searches)
        self.edits = EditCommands(self)
        self.pose_feedback = PoseFeedback(self)

        self.photo = PhotoView(self.posing)
        self.photo.on_edit_finished = self.searches.start
        # a drag's moves solved in a second process (app/workers/drag_solver.py), started on
        # the first drag
        self.drag_solver = DragSolver(ch, prior, self)
        self.drag_solver.failed.connect(lambda m: self.show_error(ConstraintError(m)))
        self.photo.drag_move = self.drag_solver.move
        self.photo.on_landmark_menu = lambda *a: self.run(self.edits.landmark_menu, *a)
        self.view3d = View3D(self.posing)
        self.view3d.setToolTip(ORBIT_HELP)
        split = QSplitter(Qt.Horizontal)
        split.addWidget(self.photo)
        split.addWidget(self.view3d)
        split.setSizes([700, 500])
        split.setChildrenCollapsible(False)
        # the docks give way before the photo does (at 800 px wide it was a 70 px strip)
        self.photo.setMinimumWidth(PHOTO_MIN_WIDTH)
        self.setCentralWidget(split)

        self.limb_choice: str | None = None  # the Sketch limb tool's limb (None: guessed)
        self._build_actions()
        self._build_toolbar()
        self._build_docks()
        self._build_menus()
        from app.window.proportions_menu import ProportionsMenu

        self.proportions_menu = ProportionsMenu(self)  # Proportions: the photo's figure
        install_posing_tools(self)  # the 3D view's tools (app/window/posing_tools.py)
        self.photo.hint.connect(self.statusBar().showMessage)
        self.photo.failed.connect(self.show_error)
        self.photo.distance_requested.connect(lambda a, b: self.run(self.edits.ask_distance, a, b))
        self.photo.limb_unknown.connect(lambda stroke: self.run(self.edits.ask_limb, stroke))
        self.view3d.hint.connect(self.statusBar().showMessage)
        self.show_posing()
        from app.window.detect_actions import DetectController

        self.detect = DetectController(self)  # File > Detect keypoints (its own module)
        self._keys_in_tooltips()
        self.sessions.autosave_timer.start(AUTOSAVE_MS)
        self.resize(settings.first_size(screen_area(self).size()))
        self.size_docks()
        if remember_layout:
            settings.restore_layout(self)
        self.sessions.refresh_photos()
        self.sessions.refresh_title()
        self.statusBar().showMessage(
            "Open a photo (Ctrl+O) or File > Open the sample photo, then drag body points onto it"
            if not self.session.items
            else TOOL_HINTS["drag"]
        )
        if self.session.items:
            s = self.session
            self.sessions.select_photo(s.current if s.current is not None else 0)

    # ------------------------------------------------------------------ the models
    @property
    def posing(self) -> Posing:
        """The open photo's editing model (a blank canvas's while none is open)."""
        return self.workspace.posing

    @property
    def session(self) -> Session:
        return self.workspace.session

    @property
    def index(self) -> int | None:
        """The open photo's index in the session (None: no photo open)."""
        return self.workspace.index

    def show_posing(self) -> None:
        """The views and the feedback follow the open photo's Posing (another photo
        was opened)."""
        p = self.posing
        self.pose_feedback.listen(p)
        self.photo.set_posing(p)
        self.view3d.set_posing(p)
        self.pose_feedback.refresh()

    # ------------------------------------------------------------------ building
    def _act(
        self,
        name: str,
        text: str,
        slot,
        keys: str | tuple[str, ...] | None = None,
        tip: str | None = None,
        icon: QStyle.StandardPixmap | None = None,
    ) -> QAction:
        """One action of the window.  Its slot is called with no argument: Qt's
        ``triggered(checked)`` never reaches a parameter (``open_photos(False)`` read
        the bool as a list of paths and did nothing)."""
        a = QAction(text, self)
        a.setObjectName(f"action_{name}")
        if keys:
            keys = (keys,) if isinstance(keys, str) else keys
            a.setShortcuts([QKeySequence(k) for k in keys])
        shown = f" ({a.shortcut().toString(QKeySequence.NativeText)})" if keys else ""
        a.setToolTip(f"{tip or text.rstrip('…')}{shown}")
        a.setStatusTip(tip or "")
        if icon is not None:
            a.setIcon(self.style().standardIcon(icon))
        a.triggered.connect(lambda checked=False, f=slot: self.run(f))
        self.actions[name] = a
        return a

    def _keys_in_tooltips(self) -> None:
        """Every menu action's tooltip names its key (also the actions other modules
        added to the menus)."""
        for _, a in menu_actions(self.menuBar()):
            key = a.shortcut().toString(QKeySequence.NativeText)
            if key and key not in a.toolTip():
                a.setToolTip(f"{a.toolTip() or a.text().replace('&', '')} ({key})")

    def run(self, fn, *args):
        """Run an action's slot (every action, menu entry and forwarded input goes
        through here): a refusal (PosetraceError) is shown; anything else is
        shown too and raised again (a bug: it must reach the log and the tests)."""
        try:
            return fn(*args)
        except PosetraceError as exc:
            self.show_error(exc)
        except Exception as exc:
            self.show_error(exc, "Internal error")
            raise
        return None

    def _build_actions(self) -> None:
        SP = QStyle.StandardPixmap
        self.actions: dict[str, QAction] = {}
        act = self._act
        ss, ed = self.sessions, self.edits
        # fmt: off
        for name, text, slot, keys, tip, icon in (
            ("open", "Open photos…", ss.open_photos, "Ctrl+O", "Add photos to the session", SP.SP_DialogOpenButton),
            ("open_folder", "Open folder of photos…", ss.open_folder, None, "Add every photo of a folder", SP.SP_DirOpenIcon),
            ("sample", "Open the sample photo", ss.open_sample, None, "A mannequin in a held-out pose: try the tools on it", None),
            ("open_session", "Open session…", ss.open_session, "Ctrl+Shift+O", "Open a saved session", None),
            ("save", "Save session", ss.save_session, "Ctrl+S", "Save the session", SP.SP_DialogSaveButton),
            ("save_as", "Save session as…", lambda: ss.save_session(ask=True), "Ctrl+Shift+S", "Save the session under another name", None),
            ("locate", "Locate photo…", ss.locate_photo, None, "The open photo moved: point the session at its new place (clicks and pose are kept)", None),
            ("keypoints", "Import detector keypoints…", ss.import_keypoints, None, "COCO or OpenPose JSON: clicks on the matching photos", None),
            ("load_cons", "Load constraints…", ed.load_constraints, None, "Replace this photo's constraints by a saved set", None),
            ("save_cons", "Save constraints…", ed.save_constraints, None, "Save this photo's constraints as JSON", None),
            ("export", "Export BVH…", ss.export_bvh, "Ctrl+E", "Export the pose on screen as BVH", SP.SP_DialogApplyButton),
            ("export_all", "Export all posed photos…", ss.export_all, "Ctrl+Shift+E", "One BVH per posed photo, into a folder", None),
            ("export_camera", "Export in the photo camera's place", lambda: ss.set_export_placement(self.actions["export_camera"].isChecked()), None, "Exported BVH files keep the pose where the photo's camera sees it (off: standing on the floor over the origin, as Blender expects)", None),
            ("picture", "Save picture…", self.save_picture, "Ctrl+Shift+P", "A PNG: the photo with the skeleton drawn on it, and the 3D view beside it", SP.SP_DesktopIcon),
            ("quit", "Quit", self.close, "Ctrl+Q", "Close posetrace (asks to save unsaved work)", SP.SP_DialogCloseButton),
            ("undo", "Undo", ed.undo, "Ctrl+Z", "Undo the last edit", SP.SP_ArrowBack),
            ("redo", "Redo", ed.redo, ("Ctrl+Shift+Z", "Ctrl+Y"), "Redo the edit undone", SP.SP_ArrowForward),
            ("remove", "Remove selected constraints", ed.remove_selected, "Delete", "Remove the constraints selected in the list", SP.SP_TrashIcon),
            ("clear", "Clear constraints", ed.clear_constraints, None, "Remove every constraint of this photo (undoable)", None),
            ("next", "Next alternative", lambda: ed.cycle(1), "Tab", "Next depth alternative of the pose", SP.SP_MediaSeekForward),
            ("prev", "Previous alternative", lambda: ed.cycle(-1), "Shift+Tab", "Previous depth alternative", SP.SP_MediaSeekBackward),
            ("resolve", "Solve from scratch", ed.solve_cold, "F5", "Solve again from the prior's most natural poses", SP.SP_BrowserReload),
            ("reset", "Reset pose", ed.reset_pose, None, "Back to the standing pose (the constraints stay)", None),
            ("focal", "Focal length…", ed.ask_focal, None, "The photo's focal length in pixels", None),
            ("prior", "Prior weight…", ed.ask_prior_weight, None, "Naturalness against the fit", None),
            ("solve_all", "Solve all photos", ss.solve_all, "Ctrl+Shift+A", "Solve every photo with clicks, in the background", None),
            ("stop_all", "Stop solving all", ss.stop_solve_all, None, "Stop Solve all photos", None),
            ("next_photo", "Next photo", lambda: ss.step_photo(1), "PgDown", "The next photo of the session", None),
            ("prev_photo", "Previous photo", lambda: ss.step_photo(-1), "PgUp", "The previous photo of the session", None),
            ("next_todo", "Next photo to pose", ss.next_todo, "Ctrl+PgDown", "The next photo not yet posed or skipped", None),
            ("skip", "Skip this photo", ss.toggle_skip, None, "Mark the open photo skipped (again: to do)", None),
            ("remove_photo", "Remove photo from session", ss.remove_photo, None, "Take the open photo out of the session (asks first)", None),
            ("fit", "Fit photo in view", self.fit_photo, "Ctrl+0", "Show the whole photo", None),
            ("shortcuts", "Keyboard shortcuts", self.show_shortcuts, "F1", "Every tool and key", SP.SP_DialogHelpButton),
            ("about", "About posetrace", self.show_about, None, "Version and what posetrace is", None),
        ):
            act(name, text, slot, keys, tip, icon)
        # fmt: on
        self.actions["export_camera"].setCheckable(True)
        self.actions["export_camera"].setChecked(settings.export_placement() == "camera")

        tools = QActionGroup(self)
        self.tool_actions: dict[str, QAction] = {}
        from core.resources import resource_path

        for tool, label, key in TOOL_KEYS:
            a = act(f"tool_{tool}", label, lambda t=tool: self.set_tool(t), key, TOOL_HINTS[tool])
            a.setIcon(QIcon(str(resource_path(f"icons/{tool}.svg"))))
            a.setCheckable(True)
            tools.addAction(a)
            self.tool_actions[tool] = a
        self.tool_actions["drag"].setChecked(True)
        self.limb_actions: dict[str, QAction] = {}
        for limb, label, key in LIMB_KEYS:
            a = act(
                f"limb_{limb}",
                f"Sketch the {label.lower()}",
                lambda n=limb: self.choose_limb(n),
                key,
                f"Sketch limb tool: the next stroke is the {label.lower()}",
            )
            self.limb_actions[limb] = a
        act(
            "limb_guess",
            "Sketch a limb, guessed from the pose",
            lambda: self.choose_limb(None),
            None,
            "Sketch limb tool: the limb is the one whose shoulder or hip is nearest the stroke",
        )

    def _build_toolbar(self) -> None:
        bar = QToolBar("Main", self)
        bar.setObjectName("main_toolbar")
        bar.setIconSize(QSize(20, 20))
        for k in ("open", "save", "export", None, "undo", "redo", None):
            bar.addSeparator() if k is None else bar.addAction(self.actions[k])
        for a in self.tool_actions.values():
            bar.addAction(a)
            # the tools with their names (what a newcomer reads), the rest icons only
            bar.widgetForAction(a).setToolButtonStyle(Qt.ToolButtonTextBesideIcon)
        # the Sketch limb tool's option: which limb the next stroke is (keys 1-4)
        self.limb_box = QComboBox()
        self.limb_box.setToolTip("Sketch limb: the limb the next stroke is (keys 1-4)")
        self.limb_box.addItem("limb: guess", None)
        for limb, label, key in LIMB_KEYS:
            self.limb_box.addItem(f"{label} ({key})", limb)
        self.limb_box.currentIndexChanged.connect(
            lambda i: self.run(self.choose_limb, self.limb_box.itemData(i))
        )
        bar.addWidget(self.limb_box)
        bar.addSeparator()
        for k in ("prev", "next", "resolve"):
            bar.addAction(self.actions[k])
        self.addToolBar(bar)
        self.toolbar = bar

    def _build_menus(self) -> None:
        def fill(menu: QMenu, keys) -> QMenu:
            for k in keys:
                menu.addSeparator() if k is None else menu.addAction(self.actions[k])
            return menu

        m = self.menuBar()
        self.menus: dict[str, QMenu] = {}
        self.menus["file"] = fill(
            m.addMenu("&File"),
            (
                "open",
                "open_folder",
                "sample",
                "open_session",
                "save",
                "save_as",
                None,
                "locate",
                "keypoints",
                "load_cons",
                "save_cons",
                None,
                "export",
                "export_all",
                "export_camera",
                "picture",
                None,
                "quit",
            ),
        )
        self.menus["edit"] = fill(m.addMenu("&Edit"), ("undo", "redo", None, "remove", "clear"))
        t = m.addMenu("&Tools")
        for a in self.tool_actions.values():
            t.addAction(a)
        t.addSeparator()
        fill(
            t.addMenu("Sketch limb: which limb"),
            [f"limb_{n}" for n, _, _ in LIMB_KEYS] + ["limb_guess"],
        )
        self.menus["tools"] = t
        p = fill(
            m.addMenu("&Pose"),
            (
                "next",
                "prev",
                "resolve",
                "reset",
                None,
                "focal",
                "prior",
                None,
                "solve_all",
                "stop_all",
            ),
        )
        limb = p.addMenu("Last limb sketch is the")
        for name, label, _ in LIMB_KEYS:
            a = limb.addAction(label.lower())
            a.setObjectName(f"action_last_limb_{name}")
            a.triggered.connect(lambda checked=False, n=name: self.run(self.edits.set_last_limb, n))
        self.menus["pose"] = p
        self.menus["photos"] = fill(
            m.addMenu("P&hotos"),
            ("next_photo", "prev_photo", "next_todo", None, "skip", "remove_photo"),
        )
        v = fill(m.addMenu("&View"), ("fit",))
        v.addSeparator()
        for dock in self.findChildren(QDockWidget):
            v.addAction(dock.toggleViewAction())
        self.toolbar.toggleViewAction().setText("Toolbar")
        v.addAction(self.toolbar.toggleViewAction())
        self.menus["view"] = v
        self.menus["help"] = fill(m.addMenu("&Help"), ("shortcuts", "about"))

    def _build_docks(self) -> None:
        # constraints: words, residuals coloured by sigma, a sketch's under the sketch
        w = QWidget()
        lay = QVBoxLayout(w)
        self.constraints = ConstraintsPanel()
        # queued: the edit rebuilds the list, which must not happen inside its own
        # itemChanged (the editor that sent it is still running)
        self.constraints.enabled_changed.connect(
            lambda cid, on: self.run(self.edits.set_enabled, cid, on), Qt.QueuedConnection
        )
        self.constraints.sigma_edited.connect(
            lambda cid, t: self.run(self.edits.sigma_typed, cid, t), Qt.QueuedConnection
        )
        self.constraints.setContextMenuPolicy(Qt.CustomContextMenu)
        self.constraints.customContextMenuRequested.connect(self.edits.constraint_menu)
        lay.addWidget(self.constraints)
        row = QHBoxLayout()
        rm = QPushButton("Remove")
        rm.clicked.connect(lambda checked=False: self.run(self.edits.remove_selected))
        row.addWidget(rm)
        row.addStretch(1)
        lay.addLayout(row)
        self.energy_label = QLabel("no constraints yet")
        self.energy_label.setWordWrap(True)
        lay.addWidget(self.energy_label)
        d = QDockWidget("Constraints", self)
        d.setObjectName("constraints_dock")
        d.setWidget(w)
        w.setMinimumWidth(SIDE_MIN_WIDTH)
        self.addDockWidget(Qt.RightDockWidgetArea, d)
        # the solver panel (pyqtgraph): energy terms and residual bars, live; it
        # scrolls when the dock is shorter than its rows need (their names never overlap)
        self.solver_panel = SolverPanel()
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QFrame.NoFrame)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        scroll.setWidget(self.solver_panel)
        scroll.setMinimumWidth(SIDE_MIN_WIDTH)
        d3 = QDockWidget("Solver", self)
        d3.setObjectName("solver_dock")
        d3.setWidget(scroll)
        self.addDockWidget(Qt.RightDockWidgetArea, d3)
        # photos of the session
        self.photo_list = PhotoList()  # a virtual list (app/window/photo_list.py)
        self.photos = self.photo_list.view
        self.photo_list.row_chosen.connect(self.sessions.photo_row_changed)
        self.photo_list.files_checked.connect(self.sessions.photos_checked)
        self.photos.setContextMenuPolicy(Qt.CustomContextMenu)
        self.photos.customContextMenuRequested.connect(self.sessions.photos_menu)
        d2 = QDockWidget("Photos", self)
        d2.setObjectName("photos_dock")
        d2.setWidget(self.photos)
        self.addDockWidget(Qt.LeftDockWidgetArea, d2)
        self.docks = {"photos": d2, "constraints": d, "solver": d3}

    def size_docks(self) -> None:
        """The side columns' first widths, from the window's: the photo and the 3D view
        get the room (at 1366 px, 135 and 350 px columns leave them 860 px)."""
        width = self.width()
        d = self.docks
        left = int(min(max(0.10 * width, 110), 160))
        right = int(min(max(0.26 * width, SIDE_MIN_WIDTH), 380))
        self.resizeDocks(
            [d["photos"], d["constraints"], d["solver"]], [left, right, right], Qt.Horizontal
        )
        column = max(self.height() - 100, 200)  # less the menu, tool and status bars
        self.resizeDocks(
            [d["constraints"], d["solver"]], [column * 4 // 9, column * 5 // 9], Qt.Vertical
        )

    # ------------------------------------------------------------------ telling the user
    def guard(self, fn, *args, **kw):
        """Call ``fn``; a refusal (PosetraceError) is shown and gives None."""
        try:
            return fn(*args, **kw)
        except PosetraceError as exc:
            self.show_error(exc)
        return None

    def show_error(self, exc: BaseException, what: str = "Not done") -> None:
        """Tell the user what was refused (their work is unchanged) or what failed."""
        self.statusBar().showMessage(f"{what}: {exc}", 10_000)
        self.last_error = str(exc)

    def say(self, text: str, msecs: int = 8000) -> None:
        """What an action did (or why it did nothing), in the status bar (shown
        afresh even when the same text is there already)."""
        self.statusBar().clearMessage()
        self.statusBar().showMessage(text, msecs)

    # ------------------------------------------------------------------ tools and view
    def set_tool(self, tool: str) -> None:
        again = self.photo.tool == tool
        self.photo.set_tool(tool)
        self.tool_actions[tool].setChecked(True)
        if again:
            label = dict((t, n) for t, n, _ in TOOL_KEYS)[tool]
            self.say(f"{label} is the tool already: {TOOL_HINTS[tool]}", 0)

    def choose_limb(self, limb: str | None) -> None:
        """The limb the next limb stroke is (None: guessed from the pose); selects
        the Sketch limb tool (keys 1-4)."""
        self.limb_choice = limb
        self.photo.limb = limb
        self.limb_box.blockSignals(True)
        self.limb_box.setCurrentIndex(max(0, self.limb_box.findData(limb)))
        self.limb_box.blockSignals(False)
        self.set_tool("limb")
        what = limb.replace("_", " ") if limb else "the limb nearest the stroke's ends"
        self.say(f"Sketch limb: draw {what} (from either end); 1-4 choose the limb")

    def fit_photo(self) -> None:
        self.photo.fit()
        self.say("the whole photo in view")

    # ------------------------------------------------------------------ picture
    def picture(self) -> QImage:
        """The photo with the overlay at the photo's resolution, and the 3D view at the
        same height on its right: one picture of the fit and of the pose."""
        from PySide6.QtGui import QPainter

        left = self.photo.render_picture()
        rgb = np.ascontiguousarray(self.view3d.render_image())
        h, w = rgb.shape[:2]
        view = QImage(rgb.data, w, h, 3 * w, QImage.Format_RGB888).copy()
        view = view.scaledToHeight(left.height(), Qt.SmoothTransformation)
        out = QImage(left.width() + view.width(), left.height(), QImage.Format_RGB32)
        out.fill(QColor(255, 255, 255))
        painter = QPainter(out)
        painter.drawImage(0, 0, left)
        painter.drawImage(left.width(), 0, view)
        painter.end()
        return out

    def save_picture(self) -> None:
        """File > Save picture…: :meth:`picture` as a PNG (written atomically)."""
        from PySide6.QtCore import QBuffer, QByteArray, QIODevice

        from core.util.fileio import atomic_write_bytes

        stem = Path(self.session.items[self.index].image).stem if self.index is not None else "pose"
        path = dialogs.save_file(self, "Save picture", f"{stem}_pose.png", "PNG (*.png)")
        if not path:
            return
        img = self.picture()
        data = QByteArray()
        buf = QBuffer(data)
        buf.open(QIODevice.WriteOnly)
        if not img.save(buf, "PNG"):
            raise PosetraceError(f"{path}: the picture could not be encoded as PNG")
        try:
            atomic_write_bytes(path, bytes(data.data()))
        except OSError as exc:
            raise PosetraceError(f"{path}: not written ({exc.strerror or exc})") from None
        self.say(
            f"saved {path}: the photo with the skeleton ({img.width()}x{img.height()}, "
            "the 3D view on the right)"
        )

    # ------------------------------------------------------------------ help
    def shortcut_rows(self) -> list[tuple[str, str, str]]:
        """(menu, action, keys) of every menu action with a key, in menu order: the
        Help > Keyboard shortcuts table (made from the actions, so it cannot go
        stale)."""
        rows = []
        for menu, a in menu_actions(self.menuBar()):
            keys = ", ".join(k.toString(QKeySequence.NativeText) for k in a.shortcuts())
            if keys:
                rows.append((menu, a.text().replace("&", ""), keys))
        return rows

    def shortcut_markdown(self) -> str:
        """The key table of docs/app.md (``python -m app.window.keys`` prints it; a test
        keeps the document equal to it)."""
        lines = ["| key | action | menu |", "|---|---|---|"]
        for menu, text, keys in self.shortcut_rows():
            shown = " or ".join(f"`{k.strip()}`" for k in keys.split(", "))
            lines.append(f"| {shown} | {text.rstrip('…')} | {menu} |")
        return "\n".join(lines) + "\n"

    def show_shortcuts(self) -> None:
        from html import escape

        from app.window.photo_view import MOUSE_HINTS

        keys = "".join(
            f"<tr><td>{escape(m)}</td><td>{escape(t)}</td><td><b>{escape(k)}</b></td></tr>"
            for m, t, k in self.shortcut_rows()
        )
        mouse = "".join(
            f"<tr><td>{escape(w)}</td><td colspan=2>{escape(h)}</td></tr>" for w, h in MOUSE_HINTS
        )
        html = (
            f"<p>{escape(ORBIT_HELP)}</p>"
            f"<h3>Mouse</h3><table cellspacing=4>{mouse}</table>"
            "<h3>Keys</h3><table cellspacing=4><tr><th align=left>menu</th>"
            f"<th align=left>action</th><th align=left>key</th></tr>{keys}</table>"
        )
        dialogs.information(self, "Keyboard shortcuts", html)
        self.say("keyboard shortcuts shown (F1)")

    def show_about(self) -> None:
        from core import __version__

        dialogs.information(
            self,
            "About posetrace",
            f"posetrace {__version__}: a natural 3D pose from a photo. Drag body points "
            "onto the photo; the pose follows under a prior learned from CMU motion "
            "capture (Wei & Chai 2011). F1 lists every key.",
        )

    # ------------------------------------------------------------------ closing
    def release_renderers(self) -> None:
        """Free every GL context the window made (3D view, thumbnails, camera view)
        now, while Qt and EGL are whole, not in finalizers at interpreter exit."""
        self.view3d.close_renderer()
        tools = getattr(self, "posing_tools", None)
        if tools is not None:
            tools.release_renderers()

    def closeEvent(self, event) -> None:
        if not self.sessions.confirm_unsaved():
            event.ignore()
            return
        self.sessions.autosave_timer.stop()
        if self.remember_layout:
            settings.save_layout(self)
        self.release_renderers()
        self.stop_processes()
        super().closeEvent(event)

    def stop_processes(self) -> None:
        """End the detection, search and drag processes and their reader threads (no
        waiting: finished results are already stored)."""
        self.detect.close()
        self.worker.shutdown()
        self.drag_solver.shutdown()


def menu_actions(bar) -> list[tuple[str, QAction]]:
    """Every action of a menu bar or menu, submenus included: (menu path, action)."""
    out: list[tuple[str, QAction]] = []

    def walk(menu: QMenu, path: str) -> None:
        for a in menu.actions():
            if a.isSeparator():
                continue
            if a.menu() is not None:
                walk(a.menu(), f"{path} > {a.text().replace('&', '')}" if path else a.text())
            else:
                out.append((path, a))

    for top in bar.actions():
        if top.menu() is not None:
            walk(top.menu(), top.text().replace("&", ""))
    return out
