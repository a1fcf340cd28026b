"""The main window: the photo (with the clicks and sketches) beside the live 3D view,
the constraint list, the session's photos.

Everything the window does is a :class:`core.annotate.posing.Posing` or
:class:`core.annotate.session.Session` call; the widgets only show the models and forward the
user's input.  Solves while dragging run on the GUI thread (warm starts take a few
milliseconds, ``posetrace bench solve``); the thorough search with cold starts and
depth flips runs in a separate process (``app/workers/search_worker.py``) after each edit and is
offered to the model, which drops it if the user has edited since.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QSize, Qt, QTimer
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
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QMainWindow,
    QMenu,
    QPushButton,
    QSplitter,
    QStyle,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from app.window import dialogs
from app.window.constraints_panel import ConstraintsPanel
from app.window.photo_view import TOOL_HINTS, PhotoView, read_photo
from app.window.posing_tools import install as install_posing_tools
from app.window.solver_panel import TERM_WORDS, SolverPanel
from app.window.view3d import View3D
from app.workers.drag_solver import DragSolver
from app.workers.search_worker import SearchWorker
from core.annotate.posing import Posing, SearchRequest, determined
from core.annotate.session import Session
from core.body.skeleton import Character
from core.errors import ConstraintError, PosetraceError
from core.solve.feedback import Feedback
from core.solve.sketch import rederive_sketches

IMAGE_FILTER = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.webp)"
SESSION_FILTER = "Sessions (*.json)"
JSON_FILTER = "JSON (*.json)"
#: what a tool's key selects (also the Tools menu's order)
TOOL_KEYS = (
    ("drag", "Drag", "D"),
    ("distance", "Distance", "I"),
    ("direction", "Direction", "O"),
    ("pin", "Pin", "P"),
    ("limb", "Sketch limb", "L"),
    ("spine", "Sketch spine", "S"),
)
#: the limbs a limb sketch can be, with the keys that choose them
LIMB_KEYS = (
    ("left_arm", "Left arm", "1"),
    ("right_arm", "Right arm", "2"),
    ("left_leg", "Left leg", "3"),
    ("right_leg", "Right leg", "4"),
)
AUTOSAVE_MS = 20_000
BATCH_SECONDS = 10.0  # each photo's search cap in Solve all (posetrace session solve's)


#: while dragging, the residual column and the solver panel are redrawn at most this
#: often (ms): about 15 times a second instead of at every mouse move
FEEDBACK_MS = 66


class MainWindow(QMainWindow):
    """posetrace's window (see the module docstring)."""

    def __init__(self, ch: Character, prior: Any, session: Session | None = None) -> None:
        super().__init__()
        self.character = ch
        self.prior = prior
        self.session = session or Session.new(ch)
        self.index: int | None = None
        self.posing = Posing.for_image(ch, prior, 1280, 960)
        # thorough searches in a worker process (app/workers/search_worker.py: a thread would
        # hold the GIL against the GUI thread); edits' searches and Solve all share it
        self.worker = SearchWorker(ch, prior, self)
        self.worker.done.connect(self._worker_done)
        self.worker.start()
        self._stored: tuple | None = None  # what store_current last copied
        self._session_serial = 0  # bumped when another session is opened
        self._posings: dict[int, Posing] = {}  # per photo, to keep each one's undo history
        self._store_timer = QTimer(self)  # edits reach the session (title *, autosave) soon
        self._store_timer.setSingleShot(True)
        self._store_timer.setInterval(400)
        self._store_timer.timeout.connect(self.store_current)
        # while dragging, the residuals and the panel follow at most every FEEDBACK_MS
        # (the mouse moves faster than anyone reads numbers); at once otherwise
        self._feedback_timer = QTimer(self)
        self._feedback_timer.setSingleShot(True)
        self._feedback_timer.setInterval(FEEDBACK_MS)
        self._feedback_timer.timeout.connect(self.update_feedback)
        self._solved = None  # the last solve's result, its warnings said after a drag
        self.searches_done = 0

        self.photo = PhotoView(self.posing)
        self.photo.on_edit_finished = self.start_search
        # a drag's moves solved in a second process (app/workers/drag_solver.py), started on
        # the first drag
        self.drag_solver = DragSolver(ch, prior, self)
        self.drag_solver.failed.connect(lambda m: self.show_error(ConstraintError(m)))
        self.photo.drag_move = self.drag_solver.move
        self.photo.on_landmark_menu = lambda *a: self._run(self.landmark_menu, *a)
        self.view3d = View3D(self.posing)
        split = QSplitter(Qt.Horizontal)
        split.addWidget(self.photo)
        split.addWidget(self.view3d)
        split.setSizes([700, 500])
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
        self.photo.distance_requested.connect(lambda a, b: self._run(self._ask_distance, a, b))
        self.photo.limb_unknown.connect(lambda stroke: self._run(self._ask_limb, stroke))
        self.view3d.hint.connect(self.statusBar().showMessage)
        self._connect_posing()
        from app.window.detect_actions import DetectController

        self.detect = DetectController(self)  # File > Detect keypoints (its own module)
        self._keys_in_tooltips()
        self.autosave_timer = QTimer(self)
        self.autosave_timer.timeout.connect(self.autosave)
        self.autosave_timer.start(AUTOSAVE_MS)
        self.resize(1400, 860)
        self.refresh_photos()
        self._refresh_title()
        self.statusBar().showMessage(
            "Open a photo (Ctrl+O) or File > Open the sample photo, then drag body points onto it"
            if not self.session.items
            else TOOL_HINTS["drag"]
        )
        if self.session.items:
            self.select_photo(self.session.current if self.session.current is not None else 0)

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
        a.triggered.connect(lambda checked=False, f=slot: self._run(f))
        self.actions[name] = a
        return a

    def _keys_in_tooltips(self) -> None:
        """Every menu action's tooltip names its key (also the actions other modules
        added to the menus)."""
        for _, a in menu_actions(self.menuBar()):
            key = a.shortcut().toString(QKeySequence.NativeText)
            if key and key not in a.toolTip():
                a.setToolTip(f"{a.toolTip() or a.text().replace('&', '')} ({key})")

    def _run(self, fn, *args):
        """Run an action's slot: a refusal (PosetraceError) is shown; anything else is
        shown too and raised again (a bug: it must reach the log and the tests)."""
        try:
            return fn(*args)
        except PosetraceError as exc:
            self.show_error(exc)
        except Exception as exc:
            self.show_error(exc, "Internal error")
            raise
        return None

    def _menu_action(self, menu: QMenu, text: str, fn, *args) -> QAction:
        """A context-menu entry (the same no-argument rule as :meth:`_act`)."""
        a = menu.addAction(text)
        a.triggered.connect(lambda checked=False: self._run(fn, *args))
        return a

    def _build_actions(self) -> None:
        SP = QStyle.StandardPixmap
        self.actions: dict[str, QAction] = {}
        act = self._act
        # fmt: off
        for name, text, slot, keys, tip, icon in (
            ("open", "Open photos…", self.open_photos, "Ctrl+O", "Add photos to the session", SP.SP_DialogOpenButton),
            ("open_folder", "Open folder of photos…", self.open_folder, None, "Add every photo of a folder", SP.SP_DirOpenIcon),
            ("sample", "Open the sample photo", self.open_sample, None, "A mannequin in a held-out pose: try the tools on it", None),
            ("open_session", "Open session…", self.open_session, "Ctrl+Shift+O", "Open a saved session", None),
            ("save", "Save session", self.save_session, "Ctrl+S", "Save the session", SP.SP_DialogSaveButton),
            ("save_as", "Save session as…", lambda: self.save_session(ask=True), "Ctrl+Shift+S", "Save the session under another name", None),
            ("locate", "Locate photo…", self.locate_photo, None, "The open photo moved: point the session at its new place (clicks and pose are kept)", None),
            ("keypoints", "Import detector keypoints…", self.import_keypoints, None, "COCO or OpenPose JSON: clicks on the matching photos", None),
            ("load_cons", "Load constraints…", self.load_constraints, None, "Replace this photo's constraints by a saved set", None),
            ("save_cons", "Save constraints…", self.save_constraints, None, "Save this photo's constraints as JSON", None),
            ("export", "Export BVH…", self.export_bvh, "Ctrl+E", "Export the pose on screen as BVH", SP.SP_DialogApplyButton),
            ("export_all", "Export all posed photos…", self.export_all, "Ctrl+Shift+E", "One BVH per posed photo, into a folder", None),
            ("picture", "Save picture…", self.save_picture, "Ctrl+Shift+P", "A PNG: the photo with the skeleton drawn on it, and the 3D view beside it", SP.SP_DesktopIcon),
            ("quit", "Quit", self.close, "Ctrl+Q", "Close posetrace (asks to save unsaved work)", SP.SP_DialogCloseButton),
            ("undo", "Undo", self.undo, "Ctrl+Z", "Undo the last edit", SP.SP_ArrowBack),
            ("redo", "Redo", self.redo, ("Ctrl+Shift+Z", "Ctrl+Y"), "Redo the edit undone", SP.SP_ArrowForward),
            ("remove", "Remove selected constraints", self.remove_selected, "Delete", "Remove the constraints selected in the list", SP.SP_TrashIcon),
            ("clear", "Clear constraints", self.clear_constraints, None, "Remove every constraint of this photo (undoable)", None),
            ("next", "Next alternative", lambda: self.cycle(1), "Tab", "Next depth alternative of the pose", SP.SP_MediaSeekForward),
            ("prev", "Previous alternative", lambda: self.cycle(-1), "Shift+Tab", "Previous depth alternative", SP.SP_MediaSeekBackward),
            ("resolve", "Solve from scratch", self.solve_cold, "F5", "Solve again from the prior's most natural poses", SP.SP_BrowserReload),
            ("reset", "Reset pose", self.reset_pose, None, "Back to the standing pose (the constraints stay)", None),
            ("focal", "Focal length…", self.ask_focal, None, "The photo's focal length in pixels", None),
            ("prior", "Prior weight…", self.ask_prior_weight, None, "Naturalness against the fit", None),
            ("solve_all", "Solve all photos", self.solve_all, "Ctrl+Shift+A", "Solve every photo with clicks, in the background", None),
            ("stop_all", "Stop solving all", self.stop_solve_all, None, "Stop Solve all photos", None),
            ("next_photo", "Next photo", lambda: self.step_photo(1), "PgDown", "The next photo of the session", None),
            ("prev_photo", "Previous photo", lambda: self.step_photo(-1), "PgUp", "The previous photo of the session", None),
            ("next_todo", "Next photo to pose", self.next_todo, "Ctrl+PgDown", "The next photo not yet posed or skipped", None),
            ("skip", "Skip this photo", self.toggle_skip, None, "Mark the open photo skipped (again: to do)", None),
            ("remove_photo", "Remove photo from session", self.remove_photo, None, "Take the open photo out of the session (asks first)", None),
            ("fit", "Fit photo in view", self.fit_photo, "Ctrl+0", "Show the whole photo", None),
            ("shortcuts", "Keyboard shortcuts", self.show_shortcuts, "F1", "Every tool and key", SP.SP_DialogHelpButton),
            ("about", "About posetrace", self.show_about, None, "Version and what posetrace is", None),
        ):
            act(name, text, slot, keys, tip, icon)
        # fmt: on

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
            lambda i: self._run(self.choose_limb, self.limb_box.itemData(i))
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
            a.triggered.connect(lambda checked=False, n=name: self._run(self.set_last_limb, n))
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
            lambda cid, on: self._run(self._set_enabled, cid, on), Qt.QueuedConnection
        )
        self.constraints.sigma_edited.connect(
            lambda cid, t: self._run(self._sigma_typed, cid, t), Qt.QueuedConnection
        )
        self.constraints.setContextMenuPolicy(Qt.CustomContextMenu)
        self.constraints.customContextMenuRequested.connect(self._constraint_menu)
        lay.addWidget(self.constraints)
        row = QHBoxLayout()
        rm = QPushButton("Remove")
        rm.clicked.connect(lambda checked=False: self._run(self.remove_selected))
        row.addWidget(rm)
        row.addStretch(1)
        lay.addLayout(row)
        self.energy_label = QLabel("no constraints yet")
        self.energy_label.setWordWrap(True)
        lay.addWidget(self.energy_label)
        d = QDockWidget("Constraints", self)
        d.setObjectName("constraints_dock")
        d.setWidget(w)
        w.setMinimumWidth(280)
        self.addDockWidget(Qt.RightDockWidgetArea, d)
        # the solver panel (pyqtgraph): energy terms and residual bars, live
        self.solver_panel = SolverPanel()
        d3 = QDockWidget("Solver", self)
        d3.setObjectName("solver_dock")
        d3.setWidget(self.solver_panel)
        self.addDockWidget(Qt.RightDockWidgetArea, d3)
        self.feedback = Feedback(self.character)
        # photos of the session
        self.photos = QListWidget()
        self.photos.currentRowChanged.connect(self._photo_row_changed)
        self.photos.setContextMenuPolicy(Qt.CustomContextMenu)
        self.photos.customContextMenuRequested.connect(self._photos_menu)
        d2 = QDockWidget("Photos", self)
        d2.setObjectName("photos_dock")
        d2.setWidget(self.photos)
        self.addDockWidget(Qt.LeftDockWidgetArea, d2)
        # the photo and the 3D view get the room: narrow side columns to start with
        self.resizeDocks([d2, d, d3], [150, 380, 380], Qt.Horizontal)
        self.resizeDocks([d, d3], [380, 480], Qt.Vertical)

    # ------------------------------------------------------------------ model wiring
    def _connect_posing(self) -> None:
        self.posing.changed.connect(self._posing_changed)
        self.photo.set_posing(self.posing)
        self.view3d.set_posing(self.posing)
        self._refresh_table()
        self._refresh_status()
        self.actions["undo"].setEnabled(self.posing.can_undo())
        self.actions["redo"].setEnabled(self.posing.can_redo())

    def _posing_changed(self, kind: str) -> None:
        if self._feedback_timer.isActive() and self.posing.dragging is None:
            self._feedback_timer.stop()  # the drag ended: the numbers of its final pose now
            self.update_feedback()
        if kind == "constraints":
            self._refresh_table()
        elif kind == "pose" and self.posing.dragging is not None:
            if not self._feedback_timer.isActive():
                self._feedback_timer.start()
        elif kind in ("pose", "hypotheses", "camera"):
            self._feedback_timer.stop()
            self.update_feedback()
        if kind in ("constraints", "pose") and self.posing.dragging is None:
            self._store_timer.start()
        if kind == "pose":  # a drag's last solve is said when the drag has ended
            self._solved = self.posing.result
        if self.posing.dragging is None and self._solved is not None:
            res, self._solved = self._solved, None
            self._say_warnings(res, "the solver")
        if kind != "drag":  # while dragging only the residuals move (update_feedback)
            self._refresh_status()
            self.actions["undo"].setEnabled(self.posing.can_undo())
            self.actions["redo"].setEnabled(self.posing.can_redo())

    def _say_warnings(self, res: Any, what: str) -> None:
        """What the solver had to work around (a numerical failure turned into the best
        finite pose, a camera guessed), in the status bar: the pose is shown, but the
        user should know it is a fallback."""
        warnings = list(getattr(res, "warnings", None) or [])
        if warnings:
            more = f" (and {len(warnings) - 2} more)" if len(warnings) > 2 else ""
            self.say(f"Note from {what}: " + "; ".join(warnings[:2]) + more, 20_000)

    def update_feedback(self) -> None:
        """The residual column and the solver panel for the pose on screen: every
        mouse move of a drag (``posetrace bench panel`` times it)."""
        p = self.posing
        res = self._feedback().residuals(p.cset, p.x)
        self.constraints.update_residuals(res)
        self.solver_panel.show_values(res, self._energy_terms(res))

    def _feedback(self) -> Feedback:
        """The residuals' model for the figure on this photo (scaled proportions make
        another character)."""
        if self.feedback.ch is not self.posing.character:
            self.feedback = Feedback(self.posing.character)
        return self.feedback

    def _energy_terms(self, res) -> dict[str, float]:
        """The energy's terms: each constraint kind's sum of squared residuals over
        sigma (what the solver minimises) and the prior's excess over its most natural
        pose (taken from the last solve when it is the pose on screen)."""
        from core.solve.feedback import natural_prior_energy

        terms: dict[str, float] = {}
        for r in res:
            if r.enabled:
                terms[r.kind] = terms.get(r.kind, 0.0) + r.ratio**2
        p = self.posing
        if p.result is not None and p.result.x is not None and np.array_equal(p.result.x, p.x):
            prior = p.result.energies.get("prior")
        else:
            prior = p.cset.prior_weight * p.solver.prior_energy(p.x)
        if prior is not None and p.solver.has_density:
            terms["prior"] = prior - p.cset.prior_weight * natural_prior_energy(p.solver)
        return terms

    def _refresh_status(self) -> None:
        p = self.posing
        r = p.result
        if r is None:
            text = "Drag a body point onto the photo to start" if not p.cset.enabled() else ""
        else:
            terms = ", ".join(f"{TERM_WORDS.get(k, k)} {v:.3g}" for k, v in r.energies.items())
            text = (
                f"energy {r.energy:.4g} ({terms}); {r.iterations} iterations in "
                f"{r.seconds * 1e3:.1f} ms, {'converged' if r.converged else r.reason}"
            )
        if len(p.hypotheses) > 1:
            text += f"\nalternative {p.hypothesis_index + 1} of {len(p.hypotheses)} (Tab cycles)"
        self.energy_label.setText(text)

    def _refresh_table(self) -> None:
        """The constraint list rebuilt (the constraints changed)."""
        from core.solve.feedback import never_met

        p = self.posing
        self.constraints.refusals = {
            c.id: why for c in p.cset if (why := never_met(self.character, c)) is not None
        }
        res = self._feedback().residuals(p.cset, p.x)
        self.constraints.show_constraints(p.cset, res)
        self.solver_panel.show_values(res, self._energy_terms(res))

    def _sigma_typed(self, cid: str, text: str) -> None:
        from core.solve.feedback import sigma_from_units

        try:
            value = float(text)
        except ValueError:
            self._refresh_table()
            raise PosetraceError(f"sigma: {text!r} is not a number") from None
        c = self.posing.cset[cid]
        try:
            self.posing.set_sigma(cid, sigma_from_units(c, value))
        finally:
            self._refresh_table()  # the value that stands (the new one, or the old)
        self.start_search()
        self.say(f"sigma of {self.feedback_name(cid)}: {text}")

    def feedback_name(self, cid: str) -> str:
        """A constraint's name in words (core.solve.feedback.constraint_name)."""
        from core.solve.feedback import constraint_name

        c = self.posing.cset[cid]
        kinds = {r.get("id"): r.get("kind") for r in self.posing.cset.sketches}
        return constraint_name(self.posing.character, c, kinds.get(c.source))

    def _guard(self, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except PosetraceError as exc:
            self.show_error(exc)
        return None

    def show_error(self, exc: BaseException, what: str = "Not done") -> None:
        """Tell the user what was refused (their work is unchanged) or what failed."""
        self.statusBar().showMessage(f"{what}: {exc}", 10_000)
        self.last_error = str(exc)

    # ------------------------------------------------------------------ actions
    def say(self, text: str, msecs: int = 8000) -> None:
        """What an action did (or why it did nothing), in the status bar (shown
        afresh even when the same text is there already)."""
        self.statusBar().clearMessage()
        self.statusBar().showMessage(text, msecs)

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

    def undo(self) -> None:
        label = self.posing.undo_label()
        if self.posing.undo():
            self._refresh_table()
            self.start_search()
            self.say(f"undone: {label}")
        else:
            self.say("nothing to undo")

    def redo(self) -> None:
        if self.posing.redo():
            self._refresh_table()
            self.start_search()
            self.say(f"redone: {self.posing.undo_label()}")
        else:
            self.say("nothing to redo")

    def cycle(self, step: int) -> None:
        p = self.posing
        if len(p.hypotheses) < 2:
            if not p.determined():
                why = "place at least 4 body points first: then the search looks for them"
            elif self.worker.pending(lambda t: t == ("edit", p.token)):
                why = "the search is still running"
            elif not p.hypotheses:
                why = "no search result yet; F5 solves again and searches"
            else:
                why = "the search found this one pose only"
            self.say(f"no alternative poses ({why})")
            return
        i = p.cycle_hypothesis(step)
        self.say(f"alternative {i + 1} of {len(p.hypotheses)}")

    def solve_cold(self) -> None:
        if self._guard(self.posing.solve, cold=True) is None and not self.posing.cset.enabled():
            self.say("nothing to solve: drag a body point onto the photo first")
            return
        self.start_search()
        self.say("solved from scratch")

    def reset_pose(self) -> None:
        self.posing.reset_pose()
        self._guard(self.posing.solve)
        self.say("pose reset to standing" + (" and solved" if self.posing.cset.enabled() else ""))

    def clear_constraints(self) -> None:
        n = len(self.posing.cset)
        if not n and not self.posing.cset.sketches:
            self.say("no constraints to clear")
            return
        self.posing.clear()
        self.say(f"cleared {n} constraint(s) (Undo brings them back)")

    def remove_selected(self) -> None:
        ids = [cid for cid in self.constraints.selected_ids() if cid in self.posing.cset]
        if not ids:
            self.say("select a constraint in the Constraints list first")
            return
        names = [self.feedback_name(cid) for cid in ids]
        for cid in ids:
            if cid in self.posing.cset:  # a sketch's constraints go with their sketch
                self._guard(self.posing.remove, cid)
        self.start_search()
        self.say(f"removed {', '.join(names[:3])}" + ("…" if len(names) > 3 else ""))

    def set_last_limb(self, limb: str) -> None:
        """The limb inference picked wrong: the last limb sketch is ``limb``."""
        sketches = [r for r in self.posing.cset.sketches if r.get("kind") == "limb"]
        if not sketches:
            raise PosetraceError("no limb sketch yet: draw one with Sketch limb (L)")
        self.posing.set_sketch_limb(sketches[-1]["id"], limb)
        self.start_search()
        self.say(f"the last limb sketch is now the {limb.replace('_', ' ')}")

    def fit_photo(self) -> None:
        self.photo.fit()
        self.say("the whole photo in view")

    # ------------------------------------------------------------------ context menus
    def landmark_menu(self, name: str | None, global_pos, click: str | None = None) -> None:
        """Right-click on a body point (or on a click on a point that is no landmark,
        e.g. a detector's neck): what can be done with it."""
        from core.solve.feedback import point_name

        p = self.posing
        menu = QMenu(self)
        add = self._menu_action
        if click and not name:
            label = point_name(self.character, p.cset[click].point)
            menu.setTitle(label)
            add(menu, f"Remove the click on {label}", self._remove_constraint, click)
            add(menu, f"Sigma of {label}…", self._ask_sigma, click)
        else:
            label = point_name(self.character, name)
            menu.setTitle(label)
            cid = p.constraint_on(name)
            if cid:
                add(menu, f"Remove the click on {label}", self._remove_constraint, cid)
                add(menu, f"Sigma of {label}…", self._ask_sigma, cid)
            pins = [c.id for c in p.cset if c.kind == "fixed" and c.point == name]
            if pins:
                add(menu, f"Unpin {label}", self._remove_constraints, pins)
            else:
                add(menu, f"Pin {label} in 3D", self._pin, name)
        dialogs.popup_menu(menu, global_pos)

    def _constraint_menu(self, pos) -> None:
        """Right-click in the constraint list."""
        cid = self.constraints.id_at(pos)
        if cid is None or cid not in self.posing.cset:
            return
        c = self.posing.cset[cid]
        name = self.feedback_name(cid)
        menu = QMenu(self)
        menu.setTitle(name)
        self._menu_action(menu, f"Remove {name}", self._remove_constraint, cid)
        self._menu_action(menu, f"Sigma of {name}…", self._ask_sigma, cid)
        self._menu_action(
            menu, "Disable" if c.enabled else "Enable", self._set_enabled, cid, not c.enabled
        )
        dialogs.popup_menu(menu, self.constraints.viewport().mapToGlobal(pos))

    def _photos_menu(self, pos) -> None:
        """Right-click in the photo list: the photo under the mouse is opened first."""
        item = self.photos.itemAt(pos)
        if item is None:
            return
        self.select_photo(self.photos.row(item))
        menu = QMenu(self)
        menu.setTitle(item.text())
        for k in ("locate", "skip", "remove_photo"):
            menu.addAction(self.actions[k])
        dialogs.popup_menu(menu, self.photos.viewport().mapToGlobal(pos))

    def _remove_constraint(self, cid: str) -> None:
        label = self.feedback_name(cid)
        self.posing.remove(cid)
        self.start_search()
        self.say(f"removed {label}")

    def _remove_constraints(self, ids: list[str]) -> None:
        for cid in ids:
            if cid in self.posing.cset:
                self.posing.remove(cid)
        self.start_search()
        self.say(f"removed {len(ids)} constraint(s)")

    def _pin(self, name: str) -> None:
        from core.solve.feedback import point_name

        self.posing.pin(name)
        self.start_search()
        self.say(f"{point_name(self.character, name)} pinned where it is in 3D")

    def _set_enabled(self, cid: str, on: bool) -> None:
        try:
            self.posing.set_enabled(cid, on)
        finally:
            self._refresh_table()
        self.start_search()
        self.say(f"{self.feedback_name(cid)} {'enabled' if on else 'disabled'}")

    # ------------------------------------------------------------------ values asked
    def _ask_sigma(self, cid: str) -> None:
        from core.solve.feedback import UNITS, sigma_from_units, sigma_in_units

        c = self.posing.cset[cid]
        name, unit = self.feedback_name(cid), UNITS.get(c.kind, "")
        v = dialogs.get_number(
            self,
            "Sigma",
            f"Sigma of {name} in {unit} (smaller: followed more strictly):",
            sigma_in_units(c),
            1e-3,
            1e4,
            3,
        )
        if v is not None:
            self.posing.set_sigma(cid, sigma_from_units(c, v))
            self.start_search()
            self.say(f"sigma of {name}: {v:g} {unit}")

    def ask_focal(self) -> None:
        f = dialogs.get_number(
            self, "Focal length", "Focal length (pixels):", self.posing.camera.focal, 10, 1e6, 1
        )
        if f is not None:
            self.posing.set_focal(f)
            self.start_search()
            self.say(f"focal length {f:g} px")

    def ask_prior_weight(self) -> None:
        w = dialogs.get_number(
            self,
            "Prior weight",
            "Weight of the pose prior (0: plain IK; larger: more natural, looser fit):",
            self.posing.cset.prior_weight,
            0.0,
            100.0,
            2,
        )
        if w is not None:
            self.posing.set_prior_weight(w)
            self.start_search()
            self.say(f"prior weight {w:g}")

    def _ask_limb(self, stroke) -> None:
        """A limb stroke far from every limb of the figure (a fresh photo): which limb
        it is, asked, not refused; the answer also becomes the tool's limb (keys 1-4
        change it)."""
        labels = [label.lower() for _, label, _ in LIMB_KEYS]
        ans = dialogs.get_item(
            self,
            "Which limb?",
            "This stroke is far from the figure's limbs. Which limb did you draw?",
            labels,
            0,
        )
        if ans is None:
            self.say("limb sketch dropped (keys 1-4 choose the limb before drawing)")
            return
        limb = LIMB_KEYS[labels.index(ans)][0]
        self.posing.sketch_limb(stroke, limb)
        self.choose_limb(limb)
        self.photo.drag_finished()
        self.say(f"sketched the {ans}; the next strokes are the {ans} too (1-4 change it)")

    def _ask_distance(self, a: str, b: str) -> None:
        now = self.posing.pixel_distance(a, b)
        d = dialogs.get_number(
            self, "Distance", f"Distance {a} – {b} in the photo (pixels):", round(now, 1), 0, 1e6, 1
        )
        if d is not None:
            self._guard(self.posing.add_distance2d, a, b, d)
            self.start_search()

    # ------------------------------------------------------------------ background search
    def start_search(self, adopt: bool = True) -> None:
        """After an edit: the thorough search in the search process (the latest wins).
        ``adopt=False`` (a photo just opened): alternatives only, the pose stays."""
        req = self.posing.search_request(adopt=adopt)
        if req is None:
            return
        # this photo's older searches would only be dropped (another photo's are kept)
        self.worker.cancel(lambda tag: tag == ("edit", req.owner))
        self.worker.submit(("edit", req.owner), req, first=True)

    def _worker_done(self, tag: Any, request: SearchRequest, out: Any) -> None:
        if tag[0] == "edit":
            self._search_done(tag, request, out)
        else:
            self._batch_done(tag, request, out)

    def _search_done(self, tag: Any, request: SearchRequest, out: Any) -> None:
        self.searches_done += 1
        if isinstance(out, Exception):
            self.show_error(out, "Background search failed")
            return
        if self.posing.offer(request, out):
            self._refresh_status()
            self.store_current()
            self._say_warnings(out, "the background search")
            return
        # a photo the user left while its search ran: the result is still theirs
        for k, p in self._posings.items():
            if p is not self.posing and p.offer(request, out):
                self._guard(
                    self.session.update_item,
                    k,
                    constraints=p.cset.to_dict(),
                    pose=[float(v) for v in p.x],
                    status=self._status(k, p),
                )
                self.refresh_photos()
                break

    def solve_all(self, only: list[int] | None = None) -> int:
        """Solve every photo of the session that has clicks and is not skipped, in the
        search process (as ``posetrace session solve``); returns how many were queued.
        The open photo's result is offered to it like any background search (dropped if
        the user edits it meanwhile); the others are stored in the session."""
        from core.annotate.posing import SearchRequest as Req

        self.store_current()
        todo = []
        for i in self.session.solvable():
            if only is not None and i not in only:
                continue
            it = self.session.items[i]
            if i == self.index:
                req = self.posing.search_request()
                if req is not None:
                    todo.append((("item", i, self._session_serial), req))
                continue
            x = self.posing.standing_pose() if it.pose is None else it.pose
            req = Req(it.constraints, x, -1, 0, 3, 10, BATCH_SECONDS)
            todo.append((("item", i, self._session_serial), req))
        if not todo:
            self.statusBar().showMessage("nothing to solve: no photo has clicks yet", 8000)
            return 0
        for tag, req in todo:
            self.worker.submit(tag, req)
        self.statusBar().showMessage(f"solving {len(todo)} photo(s) in the background…")
        return len(todo)

    def _stop_batch(self) -> bool:
        """Drop Solve all's queued photos; whether there were any."""
        if self.worker.cancel(lambda tag: tag[0] == "item"):
            self._batch_finished()
            return True
        return False

    def stop_solve_all(self) -> None:
        if self._stop_batch():
            self.say("Solve all stopped (the photo being solved finishes)")
        elif self.batch_running():
            self.say("Solve all: the last photo is being solved; it finishes")
        else:
            self.say("Solve all is not running")

    def batch_running(self) -> bool:
        """Whether Solve all photos still has photos to solve."""
        return self.worker.pending(lambda tag: tag[0] == "item") > 0

    def _batch_done(self, tag: Any, request: SearchRequest, out: Any) -> None:
        i = tag[1]
        if tag[2] != self._session_serial:  # Solve all of a session closed since
            return
        if isinstance(out, Exception):
            self.show_error(PosetraceError(f"{Path(self.session.items[i].image).name}: {out}"))
        elif i == self.index:
            # the open photo: offered like an edit's search, unless edited meanwhile
            mine = self.posing.search_request()
            if mine is not None and mine.constraints == request.constraints:
                self._search_done(tag, mine, out)
        elif (
            i < len(self.session.items) and self.session.items[i].constraints == request.constraints
        ):
            # a photo opened earlier keeps a Posing here: it is stale now, and reopening
            # the photo builds it from the stored pose
            self._posings.pop(i, None)
            cset = self.session.constraint_set(i, self.character)
            rederive_sketches(cset)  # hand-written strokes count, as in session solve
            status = "posed" if determined(cset) else "todo"
            self._guard(self.session.set_result, i, out, status=status)  # with its figure
            self.refresh_photos()
            self._refresh_title()
        left = self.worker.pending(lambda t: t[0] == "item")
        if left:
            self.statusBar().showMessage(f"solving: {left} photo(s) left…")
        else:
            self._batch_finished()

    def _batch_finished(self) -> None:
        self.statusBar().showMessage(f"solved; {self.session.progress()}", 10_000)
        self.refresh_photos()

    def wait_for_search(self, msecs: int = 30_000) -> bool:
        """Block until the workers are idle (tests, closing)."""
        ok = self.worker.wait(msecs / 1000)
        from PySide6.QtCore import QCoreApplication

        QCoreApplication.processEvents()
        return ok

    # ------------------------------------------------------------------ photos and session
    def open_photos(self, paths: list[str] | None = None) -> list[int]:
        """Add photos to the session (File > Open photos asks for them): the readable
        ones are opened, the others listed with the reason (one message)."""
        if paths is None:
            paths = dialogs.open_files(self, "Open photos", IMAGE_FILTER)
            if not paths:
                return []
        return self._add_photos(paths)

    def open_folder(self) -> list[int]:
        folder = dialogs.open_folder(self, "Open every photo of a folder")
        if not folder:
            return []
        return self._add_photos([folder])

    def _add_photos(self, paths: list[str]) -> list[int]:
        skipped: list[tuple[Path, str]] = []
        idx = self.session.add_images(paths, skipped=skipped)
        self.refresh_photos()
        if idx:
            self.select_photo(idx[0])
        parts = [f"opened {len(idx)} photo(s)"]
        if not idx and not skipped:
            parts = ["nothing new: those photos are already in the session (or no images there)"]
        if skipped:
            lines = "\n".join(f"{p.name}: {why}" for p, why in skipped)
            parts.append(
                f"skipped {len(skipped)} unreadable: "
                + "; ".join(f"{p.name} ({why})" for p, why in skipped[:3])
                + ("…" if len(skipped) > 3 else "")
            )
            dialogs.warning(
                self,
                "Some photos were not opened",
                f"Opened {len(idx)} photo(s). Skipped {len(skipped)} that cannot be read:\n"
                + lines,
            )
        self.say("; ".join(parts), 15_000)
        return idx

    def open_sample(self) -> None:
        """The shipped sample photo (a mannequin in a held-out pose): try the tools."""
        from core.resources import resource_path

        self._add_photos([str(resource_path("photos/mannequin_kick.jpg"))])

    def select_photo(self, i: int) -> None:
        if self.index == i:
            return
        self.store_current()
        item = self.session.items[i]
        try:
            cset = self.session.constraint_set(i, self.character)
        except PosetraceError as exc:
            self.show_error(exc)
            return
        cached = self._posings.get(i)
        if cached is not None and cached.cset.to_dict() == cset.to_dict():
            self.posing = cached  # the photo's undo history is kept while the window is open
        else:
            try:
                posing = Posing(self.character, self.prior, cset, item.pose)
            except PosetraceError as exc:  # e.g. a hand-edited session without a camera
                self.show_error(PosetraceError(f"{item.image}: {exc}"))
                return
            self.posing = posing
            self._posings[i] = posing
        self.index = i
        self._stored = (i, id(self.posing), self.posing.edits, self.posing.x.tobytes())
        self.session.select(i)
        self._connect_posing()
        self._show_image()
        self.view3d.frame(fit=True)
        if not self.posing.hypotheses:  # e.g. solved in a batch: its alternatives, for Tab
            self.start_search(adopt=False)
        self.photos.blockSignals(True)
        self.photos.setCurrentRow(i)
        self.photos.blockSignals(False)
        self._refresh_title()

    def _show_image(self) -> None:
        """The open photo's image under the overlay (a blank canvas when it is missing:
        the pose and clicks are kept and File > Locate photo… finds it)."""
        path = self.session.resolve_image(self.index)
        img, problem = read_photo(path)  # as every reader decodes it (EXIF orientation too)
        if img is None:
            what = "missing" if not _exists(path) else f"unreadable ({problem or 'damaged'})"
            self.say(
                f"{path}: image {what}; the pose and clicks are kept (File > Locate photo… "
                "points the session at its new place)",
                20_000,
            )
        else:
            self.say(TOOL_HINTS[self.photo.tool], 0)
        self.photo.set_photo(img)

    def _photo_row_changed(self, row: int) -> None:
        if 0 <= row < len(self.session.items):
            self.select_photo(row)

    def step_photo(self, step: int) -> None:
        n = len(self.session.items)
        if not n:
            self.say("no photos yet: File > Open photos… (Ctrl+O)")
            return
        i = 0 if self.index is None else (self.index + step) % n
        if i == self.index:
            self.say("this is the session's only photo")
            return
        self.select_photo(i)
        self.say(f"photo {i + 1} of {n}: {Path(self.session.items[i].image).name}")

    def next_todo(self) -> None:
        if not self.session.items:
            self.say("no photos yet: File > Open photos… (Ctrl+O)")
            return
        self.store_current()
        i = self.session.next_todo(self.index)
        if i is None or i == self.index:
            self.say(f"no other photo to pose ({self.session.progress()})")
            return
        self.select_photo(i)
        self.say(f"next photo to pose: {Path(self.session.items[i].image).name}")

    def _need_photo(self) -> int:
        if self.index is None:
            raise PosetraceError("no photo open: File > Open photos… (Ctrl+O) first")
        return self.index

    def toggle_skip(self) -> None:
        i = self._need_photo()
        self.store_current()
        skipped = self.session.items[i].status == "skipped"
        status = ("posed" if self.posing.determined() else "todo") if skipped else "skipped"
        self.session.update_item(i, status=status)
        self.refresh_photos()
        self._refresh_title()
        self.say(f"{Path(self.session.items[i].image).name}: {status}")

    def remove_photo(self) -> None:
        i = self._need_photo()
        name = Path(self.session.items[i].image).name
        ans = dialogs.question(
            self,
            "Remove photo",
            f"Remove {name} from the session? Its clicks and pose are lost "
            "(the image file stays where it is).",
            ("yes", "cancel"),
            "cancel",
        )
        if ans != "yes":
            self.say(f"{name} kept")
            return
        self.session.remove(i)
        self._posings = {(k if k < i else k - 1): v for k, v in self._posings.items() if k != i}
        self._session_serial += 1  # Solve-all results are tagged with item indices
        self.index = None
        self.refresh_photos()
        if self.session.items:
            self.select_photo(min(i, len(self.session.items) - 1))
        else:
            self._blank_posing()
        self._refresh_title()
        self.say(f"removed {name} from the session")

    def locate_photo(self) -> None:
        """The open photo's file moved: point the session at its new place (the
        clicks and pose stay; the new file must have the same size)."""
        i = self._need_photo()
        old = self.session.resolve_image(i)
        path = dialogs.open_file(
            self, f"Locate {old.name}", IMAGE_FILTER, str(old.parent if old.parent.is_dir() else "")
        )
        if not path:
            return
        self.session.relocate(i, path)
        self._show_image()
        self.refresh_photos()
        self._refresh_title()
        self.say(f"{old.name} is now {path}")

    def forget_posing(self, i: int) -> None:
        """Drop photo ``i``'s posing (and its undo history): it is rebuilt from the
        session the next time the photo is opened (after its constraints changed there)."""
        self._posings.pop(i, None)

    def store_current(self) -> None:
        """Copy the current photo's constraints and pose into the session (when they
        changed since the last copy: browsing is not an edit)."""
        if self.index is None:
            return
        p = self.posing
        stamp = (self.index, id(p), p.edits, p.x.tobytes())
        if stamp == self._stored:
            return
        self._stored = stamp
        status = self._status(self.index, p)
        self._guard(
            self.session.update_item,
            self.index,
            constraints=p.cset.to_dict(),
            pose=[float(v) for v in p.x],
            status=status,
        )
        self.refresh_photos()
        self._refresh_title()

    def _status(self, i: int, p: Posing) -> str:
        """posed: the figure pinned down by the clicks (core.annotate.posing.determined, as
        ``posetrace session solve``); skipped stays skipped."""
        if self.session.items[i].status == "skipped":
            return "skipped"
        return "posed" if p.determined() else "todo"

    def refresh_photos(self) -> None:
        """The session's photos: ticked when posed, a dash when skipped, a warning
        icon and colour when the image is missing (never ticked then)."""
        self.photos.blockSignals(True)
        self.photos.clear()
        warn = self.style().standardIcon(QStyle.StandardPixmap.SP_MessageBoxWarning)
        for i, it in enumerate(self.session.items):
            name = Path(it.image).name
            path = self.session.resolve_image(i)
            if not _is_file(path):
                what = "missing" if not _exists(path) else "not a file"
                row = QListWidgetItem(warn, f"{name} ({what})")
                row.setForeground(QColor(200, 60, 30))
                row.setToolTip(
                    f"{what}: {path}\nits clicks and pose are kept ({it.status}); "
                    "File > Locate photo… points the session at its new place"
                )
                row.setData(Qt.UserRole, "missing")
            else:
                mark = {"posed": "✓ ", "skipped": "– "}.get(it.status, "")
                row = QListWidgetItem(f"{mark}{name}")
                row.setToolTip(f"{path}\n{it.status}")
                row.setData(Qt.UserRole, it.status)
            self.photos.addItem(row)
        if self.index is not None:
            self.photos.setCurrentRow(self.index)
        self.photos.blockSignals(False)

    def _refresh_title(self) -> None:
        name = self.session.path.name if self.session.path else "unsaved session"
        dirty = " *" if self.session.dirty else ""
        self.setWindowTitle(f"posetrace – {name}{dirty}")

    def save_session(self, ask: bool = False) -> bool:
        self.store_current()
        path = self.session.path
        if ask or path is None:
            fn = dialogs.save_file(self, "Save session", "session.json", SESSION_FILTER)
            if not fn:
                return False
            path = Path(fn)
        try:
            self.session.save(path)
        except (PosetraceError, OSError) as exc:
            self.show_error(exc)
            dialogs.warning(self, "Not saved", str(exc))
            return False
        self._refresh_title()
        self.say(f"saved {path}", 5000)
        return True

    def open_session(self, path: str | None = None) -> None:
        if path is None:
            path = dialogs.open_file(self, "Open session", SESSION_FILTER)
        if not path or not self.confirm_unsaved():
            return
        try:
            s = None
            if Session.has_recovery(path):
                ans = dialogs.question(
                    self,
                    "Recover unsaved work?",
                    f"{path} has unsaved changes from a session that did not close "
                    "(its autosave is newer). Recover them?",
                    ("yes", "no"),
                )
                if ans == "yes":
                    s = Session.recover(path, self.character)
            if s is None:
                s = Session.load(path, self.character)
        except (PosetraceError, OSError) as exc:
            self.show_error(exc)
            dialogs.warning(self, "Cannot open", str(exc))
            return
        self.set_session(s)
        missing = s.missing_images()
        self.say(
            f"opened {path}: {len(s.items)} photo(s)"
            + (f", {len(missing)} missing (File > Locate photo…)" if missing else ""),
            15_000,
        )

    def set_session(self, s: Session) -> None:
        """Show session ``s`` (the old one's Solve all stops; its late results are
        ignored)."""
        self._stop_batch()  # the old session's photos
        self.session = s
        self.detect.follow_session(s)  # on-open detection listens to the new session
        self._session_serial += 1
        self.index = None
        self._posings.clear()
        self.refresh_photos()
        if s.items:
            self.select_photo(s.current if s.current is not None else 0)
        else:
            self._blank_posing()
        self._refresh_title()

    def _blank_posing(self) -> None:
        """No photo open: a blank canvas with the standing figure."""
        self.posing = Posing.for_image(self.character, self.prior, 1280, 960)
        self._connect_posing()
        self.photo.set_photo(None)
        self.view3d.frame(fit=True)

    def autosave(self) -> None:
        self.store_current()
        if self.session.path is not None and self.session.dirty:
            self._guard(self.session.autosave)

    def export_bvh(self, path: str | None = None) -> None:
        if path is None:
            stem = (
                Path(self.session.items[self.index].image).stem
                if self.index is not None
                else "pose"
            )
            path = dialogs.save_file(self, "Export BVH", f"{stem}.bvh", "BVH (*.bvh)")
        if not path:
            return
        try:
            self.posing.export_bvh(path)
        except (PosetraceError, OSError) as exc:
            self.show_error(exc)
            dialogs.warning(self, "Not exported", str(exc))
            return
        self.say(f"exported {path}", 5000)

    def export_all(self, folder: str | None = None) -> list[Path]:
        """One BVH per posed photo of the session (File menu; also ``posetrace session
        export``)."""
        self.store_current()
        if not any(it.status == "posed" for it in self.session.items):
            self.say(
                "no posed photo to export yet: a photo is posed once 4 or more body "
                "points are placed (or after Solve all photos)"
            )
            return []
        if folder is None:
            folder = dialogs.open_folder(self, "Export all posed photos to")
        if not folder:
            return []
        try:
            written = self.session.export_bvhs(folder)
        except (PosetraceError, OSError) as exc:
            self.show_error(exc)
            dialogs.warning(self, "Not exported", str(exc))
            return []
        n_left = len(self.session.items) - len(written)
        self.say(f"exported {len(written)} BVH files to {folder} ({n_left} photos not posed)")
        return written

    def import_keypoints(self, path: str | None = None) -> None:
        """Detector keypoints (COCO or OpenPose JSON, a file or a folder) become clicks
        on the matching photos (``posetrace session import-keypoints``)."""
        from core.photo.keypoints import import_keypoints

        if not self.session.items:
            self.say("no photos yet: open the photos first, then import their keypoints")
            return
        if path is None:
            path = dialogs.open_file(self, "Import keypoints", JSON_FILTER)
        if not path:
            return
        self.store_current()
        try:
            report = import_keypoints(self.session, path)
        except (PosetraceError, OSError) as exc:
            self.show_error(exc)
            dialogs.warning(self, "Not imported", str(exc))
            return
        for k in report.imported:  # photos opened earlier are rebuilt from the session
            if k != self.index:
                self._posings.pop(k, None)
        if self.index in report.imported:  # the open photo: one undoable edit
            self._guard(
                self.posing.replace_constraints,
                self.session.items[self.index].constraints,
                "import keypoints",
            )
        self.refresh_photos()
        if report.imported:
            self.solve_all(only=sorted(report.imported))  # every imported photo, on the worker
        parts = [f"keypoints imported for {len(report.imported)} photo(s)"]
        for what, names in (
            ("with no photo", report.unmatched),
            ("naming several photos", report.ambiguous),
            ("with nobody detected", report.empty),
        ):
            if names:
                parts.append(f"{len(names)} {what}: {', '.join(map(str, names[:3]))}")
        self.say("; ".join(parts), 15_000)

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

    def save_constraints(self, path: str | None = None) -> None:
        if path is None:
            path = dialogs.save_file(self, "Save constraints", "constraints.json", JSON_FILTER)
        if path:
            self.posing.save_constraints(path)
            self.say(f"saved {len(self.posing.cset)} constraint(s) to {path}")

    def load_constraints(self, path: str | None = None) -> None:
        if path is None:
            path = dialogs.open_file(self, "Load constraints", JSON_FILTER)
        if path:
            self.posing.load_constraints(path)
            self.start_search()
            self.say(f"loaded {len(self.posing.cset)} constraint(s) from {path}")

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
            shown = " or ".join(f"`{k.strip()}`" for k in keys.split(","))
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
            "<h3>Keys</h3><table cellspacing=4><tr><th align=left>menu</th>"
            f"<th align=left>action</th><th align=left>key</th></tr>{keys}</table>"
            f"<h3>Mouse</h3><table cellspacing=4>{mouse}</table>"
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
    def confirm_unsaved(self) -> bool:
        """Before the session is replaced or the window closes: unsaved work asks Save
        / Discard / Cancel (the autosave keeps it meanwhile).  False: stay."""
        self.store_current()
        if not (self.session.dirty and self.session.items):
            return True
        name = self.session.path.name if self.session.path else "The session"
        ans = dialogs.question(
            self,
            "Unsaved changes",
            f"{name} has unsaved changes. Save them first?",
            ("save", "discard", "cancel"),
        )
        if ans == "cancel":
            self.say("kept open: the session is not saved")
            return False
        return ans == "discard" or self.save_session()

    def release_renderers(self) -> None:
        """Free every GL context the window made (3D view, thumbnails, camera view)
        now, while Qt and EGL are whole, not in finalizers at interpreter exit."""
        self.view3d.close_renderer()
        tools = getattr(self, "posing_tools", None)
        if tools is not None:
            tools.release_renderers()

    def closeEvent(self, event) -> None:
        if not self.confirm_unsaved():
            event.ignore()
            return
        self.autosave_timer.stop()
        self.release_renderers()
        self.stop_processes()
        super().closeEvent(event)

    def stop_processes(self) -> None:
        """End the detection, search and drag processes and their reader threads (no
        waiting: finished results are already stored)."""
        self.detect.close()
        self.worker.shutdown()
        self.drag_solver.shutdown()


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):  # e.g. a name too long for this file system
        return False


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except (OSError, ValueError):
        return False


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
