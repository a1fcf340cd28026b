"""File > Detect keypoints in the window: BlazePose in a background process, its points
drawn apart from the user's clicks, each one draggable into a click.

:class:`DetectController` adds its actions to the window's File menu (QActions, so the
window's every-action test triggers them), runs detection in ``app.workers.detect_process`` (a
process: MediaPipe never holds the GUI thread), shows progress in the status bar and
can be stopped. A result becomes constraints with :func:`core.photo.detect.apply_to_set`
(the user's clicks win); on the open photo as one undoable edit, then searched.
Preferences: "Detect on opening photos" (QSettings ``detect/on_open``).

Drawing: an item over the photo rings each detected point, cyan when in use, grey and
dashed when below the confidence threshold (kept, off). Dragging an enabled one makes
it the user's click (``core.annotate.posing``); pressing on an off one switches it on first.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from typing import Any

import numpy as np
from PySide6.QtCore import QEvent, QObject, QPointF, QRectF, QSettings, Qt, Signal
from PySide6.QtGui import QAction, QColor, QKeySequence, QPen
from PySide6.QtWidgets import QGraphicsItem

from core.annotate.changes import Change
from core.errors import PosetraceError
from core.photo import detect as D
from core.photo.doubt import Check, check_scores, doubtful
from core.photo.find import Found, known_person_at
from core.photo.verdict import verdict
from core.solve.constraints import Point2D

DETECTED = QColor(0, 190, 220)
OFF = QColor(150, 150, 150)
DOUBT = QColor(255, 140, 0)  # a joint worth checking (core.photo.doubt)
SETTING_ON_OPEN = "detect/on_open"


class _Overlay(QGraphicsItem):
    """Rings around the detector's points of the photo on screen (scene = pixels)."""

    def __init__(self, controller: DetectController) -> None:
        super().__init__()
        self.c = controller
        self.setZValue(10)
        self.setAcceptedMouseButtons(Qt.NoButton)

    def boundingRect(self) -> QRectF:
        cam = self.c.window.posing.camera
        return QRectF(-50, -50, cam.width + 100, cam.height + 100)

    def paint(self, painter, option, widget=None) -> None:
        s = 1.0 / max(painter.worldTransform().m11(), 1e-6)
        for c in self.c.detected_points():
            x, y = (float(v) for v in c.target)
            if c.enabled:
                painter.setPen(QPen(DETECTED, 2.0 * s))
                r = 8.0 * s
            else:
                painter.setPen(QPen(OFF, 1.5 * s, Qt.DashLine))
                r = 6.0 * s
            painter.setBrush(Qt.NoBrush)
            painter.drawEllipse(QPointF(x, y), r, r)
        checks = self.c.doubtful_joints()
        if not checks:
            return
        px = self.c.window.posing.landmark_pixels()
        for k, c in enumerate(checks):  # worst first: the worst ring the thickest
            uv = px.get(c.joint)
            if uv is None or not np.all(np.isfinite(uv)):
                continue
            current = c.joint == self.c.checking
            painter.setPen(QPen(DOUBT, (5.0 if current else 3.0) * s, Qt.DashLine))
            painter.setBrush(Qt.NoBrush)
            r = (20.0 if current else 15.0) * s
            painter.drawEllipse(QPointF(*uv), r, r)
            font = painter.font()
            font.setPixelSize(max(1, round(15 * s)))
            font.setBold(True)
            painter.setFont(font)
            painter.drawText(QPointF(uv[0] + r, uv[1] - r), f"?{k + 1}")


class DetectController(QObject):
    """The window's Detect keypoints actions and their background process."""

    _reply = Signal(object)  # from the reader thread

    def __init__(self, window) -> None:
        super().__init__(window)
        self.window = window
        self.people: dict[str, list[D.DetectedPerson]] = {}  # photo path -> people
        self.person: dict[str, Any] = {}  # photo path -> an index or a pixel (the user's pick)
        self.chosen: dict[str, tuple[int | None, str]] = {}  # photo path -> (index, why)
        self.why: dict[str, str] = {}  # photo path -> which person was taken and why
        self.found: dict[str, Found] = {}  # photo path -> the person taken, for the verdict
        self.checking: str | None = None  # the joint Next joint to check selected
        self._checks: tuple[tuple, list[Check]] = ((), [])
        self._watched = None  # the Posing whose search results are awaited
        self._awaiting: str | None = None  # the photo whose verdict waits for the search
        self.min_confidence = D.DEFAULT_MIN_CONFIDENCE
        self.depth = True
        self._proc: subprocess.Popen | None = None
        self._readers: list[threading.Thread] = []
        self._queue: list[str] = []
        self._busy: str | None = None
        self._serial = 0
        self._total = 0
        self._done = 0
        self._picking = False
        # a pick to answer: the click, and the index of the photo's person it replaces
        self._at: dict[str, tuple[float, float, int | None]] = {}
        self._reply.connect(self._on_reply)
        self._build_actions()
        self.overlay = _Overlay(self)
        window.photo.scene().addItem(self.overlay)
        window.photo.viewport().installEventFilter(self)
        self._session = None
        self.follow_session(window.session)

    # ------------------------------------------------------------------ actions
    def _build_actions(self) -> None:
        w = self.window

        def act(text, slot, key=None, tip=None, checkable=False) -> QAction:
            a = QAction(text, w, checkable=checkable)
            if key:
                a.setShortcut(QKeySequence(key))
            a.setToolTip(tip or text)
            a.triggered.connect(slot)
            return a

        self.actions = {
            "detect": act(
                "Detect keypoints",
                lambda checked=False: self.detect_current(),
                "Ctrl+K",
                "Detect the person's joints in this photo (MediaPipe BlazePose)",
            ),
            "detect_all": act(
                "Detect keypoints on all photos", lambda checked=False: self.detect_all()
            ),
            "detect_stop": act("Stop detecting", lambda checked=False: self.stop()),
            "detect_pick": act(
                "Pick the detected person…",
                lambda checked=False: self.arm_pick(),
                tip="Click on a person in the photo: the detected points are that person's",
            ),
            "detect_check": act(
                "Next joint to check",
                lambda checked=False: self.next_check(),
                "Ctrl+J",
                "Select the next joint Detect is least sure of, worst first (they are ringed "
                "in orange); the status says why",
            ),
            "detect_on_open": act(
                "Detect keypoints on opening photos",
                lambda checked=False: self.set_on_open(checked),
                checkable=True,
            ),
        }
        self.actions["detect_on_open"].setChecked(self.on_open())
        if not D.available():
            hint = D.install_hint()
            for a in self.actions.values():
                a.setToolTip(hint)
        w.actions.update(self.actions)
        file_menu = next(a.menu() for a in w.menuBar().actions() if a.menu() and "File" in a.text())
        before = w.actions.get("keypoints")
        for k in (
            "detect",
            "detect_all",
            "detect_stop",
            "detect_pick",
            "detect_check",
            "detect_on_open",
        ):
            file_menu.insertAction(before, self.actions[k]) if before else file_menu.addAction(
                self.actions[k]
            )

    # ------------------------------------------------------------------ preferences
    def on_open(self) -> bool:
        return QSettings().value(SETTING_ON_OPEN, False, type=bool)

    def set_on_open(self, on: bool) -> None:
        QSettings().setValue(SETTING_ON_OPEN, bool(on))
        self.actions["detect_on_open"].setChecked(bool(on))
        self._status(
            "photos you open are detected from now on"
            if on
            else "photos you open are no longer detected",
            8000,
        )

    def follow_session(self, session) -> None:
        """Listen to ``session`` (the window's, also after File > Open session, which
        replaces it): photos added to it are detected when the preference is on. The
        old session's queued photos are dropped; they are not in the window any more."""
        if session is self._session:
            return
        if self._session is not None:
            self._session.changed.disconnect(self._session_changed)
            if self.running():
                self.close()
                self._serial += 1  # a late reply for the old session is ignored
        self._session = session
        session.changed.connect(self._session_changed)

    def _session_changed(self, kind: str, index: Any) -> None:
        if kind == "added" and self.on_open() and index is not None:
            self.enqueue([index])

    # ------------------------------------------------------------------ requests
    def _status(self, text: str, ms: int = 0) -> None:
        self.window.statusBar().showMessage(text, ms)

    def _unavailable(self) -> bool:
        if D.available():
            return False
        self.window.show_error(D.DetectError(D.install_hint()), "No detector")
        self._status(D.install_hint(), 20_000)
        return True

    def detect_current(self) -> None:
        if self.window.index is None:
            self._status("Open a photo first (Ctrl+O)", 5000)
            return
        self.enqueue([self.window.index])

    def detect_all(self) -> None:
        if not self.window.session.items:
            self._status("no photos yet: File > Open photos… (Ctrl+O)", 8000)
            return
        self.enqueue(list(range(len(self.window.session.items))))

    def enqueue(self, items: list[int]) -> None:
        if not items or self._unavailable():
            return
        paths = [str(self.window.session.resolve_image(i)) for i in items]
        new = [p for p in paths if p not in self._queue and p != self._busy]
        if self._busy is None and not self._queue:
            self._total, self._done = 0, 0
        self._queue.extend(new)
        self._total += len(new)
        if not new:
            self._status(f"already detecting: {self._total - self._done} photo(s) to go", 8000)
        self._next()

    def running(self) -> bool:
        return self._busy is not None or bool(self._queue)

    def stop(self) -> None:
        """Cancel: queued photos are dropped, the running one is abandoned."""
        was = self.running()
        self._queue.clear()
        self._busy = None
        self._serial += 1  # a late reply of the old process is ignored
        self._kill()
        if was:
            self._status(f"Detection stopped ({self._done} of {self._total} photos done)", 10_000)
        else:
            self._status("Detection is not running", 5000)

    def _kill(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        # the reader thread sees the end of the pipe and stops: joined, so it cannot
        # emit into this object while Qt deletes it (at exit)
        for t in self._readers:
            t.join(timeout=5)
        self._readers = []

    def close(self) -> None:
        self._queue.clear()
        self._busy = None
        self._kill()

    def _start(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "app.workers.detect_process"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            serial = self._serial
            reader = threading.Thread(target=self._read, args=(self._proc, serial), daemon=True)
            reader.start()
            alive = [t for t in self._readers if t.is_alive()]
            self._readers = alive + [reader]
        return self._proc

    def _read(self, proc: subprocess.Popen, serial: int) -> None:  # reader thread
        for line in proc.stdout:
            try:
                self._reply.emit((serial, json.loads(line)))
            except (RuntimeError, ValueError):
                return
        try:
            self._reply.emit((serial, {"id": None, "ended": True}))
        except RuntimeError:
            return

    def _next(self) -> None:
        if self._busy is not None or not self._queue:
            return
        path = self._queue.pop(0)
        self._busy = path
        req: dict[str, Any] = {"id": path, "path": path}
        if path in self._at:  # a pick: the person at the click, among those known or not
            x, y, current = self._at[path]
            req |= {"at": [x, y], "current": current}
            req["people"] = [p.to_dict() for p in self.people.get(path) or []]
            self._status("Looking for the person at the click…")
        else:
            self._status(f"Detecting keypoints: {self._done + 1} of {self._total} ({path})…")
        try:
            proc = self._start()
            proc.stdin.write(json.dumps(req) + "\n")
            proc.stdin.flush()
        except OSError as exc:
            self._busy = None
            self.window.show_error(PosetraceError(f"detection process: {exc}"), "Not detected")

    def wait(self, msecs: int = 60_000) -> bool:
        """Process events until the queue is empty (tests, scripts)."""
        from PySide6.QtCore import QCoreApplication, QElapsedTimer, QThread

        t = QElapsedTimer()
        t.start()
        while self.running() and t.elapsed() < msecs:
            QCoreApplication.processEvents()
            QThread.msleep(10)
        return not self.running()

    def _on_reply(self, msg) -> None:
        serial, reply = msg
        if serial != self._serial:
            return  # from a stopped run
        if reply.get("ended"):
            if self._busy is not None:  # the process died under a photo: report, go on
                path, self._busy = self._busy, None
                self.window.show_error(PosetraceError(f"{path}: the detector stopped"))
                self._proc = None
                self._next()
            return
        path, self._busy = reply.get("id"), None
        self._done += 1
        self._at.pop(path, None)  # a pick is answered (or failed) with this reply
        if "error" in reply:
            self.window.show_error(PosetraceError(reply["error"]), "Not detected")
        else:
            try:
                self.people[path] = [D.person_from_dict(d) for d in reply["people"]]
                if "at" in reply:  # a pick's answer: the person at the click, if any
                    if reply.get("chosen") is None:
                        self._status(
                            "Nobody found at the click: click on the person's chest or "
                            "belly, or drag their joints in by hand",
                            15_000,
                        )
                        return self._next()
                    self.person.pop(path, None)  # the pick's person, and its why
                self.chosen[path] = (reply.get("chosen"), reply.get("why", ""))
                self.apply(path)
            except PosetraceError as exc:
                self.window.show_error(exc, "Not detected")
        if self._queue:
            self._next()
        elif self._done == 1 and "error" not in reply:
            v = self.verdict_of(path)  # nobody found: not in self.found
            if v.ok and "at" in reply:
                self._status(f"Picked {self.why[path]}", 15_000)
            elif v.ok:
                self._status(f"Keypoints detected on 1 photo: {self.why[path]}", 15_000)
            else:
                self._status(v.text, 30_000)
        else:
            self._status(f"Keypoints detected on {self._done} photo(s)", 10_000)

    # ------------------------------------------------------------------ results
    def _item_of(self, path: str) -> int | None:
        s = self.window.session
        for i in range(len(s.items)):
            if str(s.resolve_image(i)) == path:
                return i
        return None

    def apply(self, path: str) -> None:
        """The chosen person's points into the photo's constraints (the user's win)."""
        i = self._item_of(path)
        people = self.people.get(path) or []
        if i is None:
            return
        w = self.window
        if not people:
            self.found.pop(path, None)
            self._status(verdict(None).text, 30_000)
            return
        auto, why = self.chosen.get(path, (None, ""))
        if path in self.person or auto is None:
            p = D.choose(people, self.person.get(path, "largest"))
            why = "the person picked" if path in self.person else why
        else:
            p = people[auto]
        self.why[path] = why
        self.found[path] = Found(p, people, why)
        cons = D.to_constraints(w.character, p, "photo", self.min_confidence, self.depth)
        if i == w.index:
            cset = w.posing.cset.copy()
            D.apply_to_set(cset, cons)
            w.posing.replace_constraints(cset, "detect keypoints")
            self._await_search(path)
            w.searches.start()
        else:
            w.sessions.store_current()
            cset = w.session.constraint_set(i)
            D.apply_to_set(cset, cons)
            w.session.update_item(i, constraints=cset)
            w.sessions.forget_posing(i)  # rebuilt from the session when opened
            w.sessions.solve_all(only=[i])
        w.sessions.refresh_photos()
        self.overlay.update()

    # ------------------------------------------------------------------ doubts
    def verdict_of(self, path: str, solved: bool = False):
        """Detect's verdict on a photo (core.photo.verdict): with the prior energy of
        the pose on screen once the search has solved it."""
        found = self.found.get(path)
        if found is None:
            return verdict(None)
        p = self.window.posing
        energy = p.solver.prior_energy(p.x) if solved else None
        return verdict(found, energy, p.camera.width, p.camera.height)

    def _await_search(self, path: str) -> None:
        """Say the verdict again when the search has posed the figure (a crumpled pose
        shows only then)."""
        p = self.window.posing
        if self._watched is not p:
            if self._watched is not None:
                self._watched.changed.disconnect(self._posing_changed)
            p.changed.connect(self._posing_changed)
            self._watched = p
        self._awaiting = path

    def _posing_changed(self, kind: Change, *args) -> None:
        w = self.window
        if kind != Change.HYPOTHESES or self._awaiting is None or w.index is None:
            return
        path, self._awaiting = self._awaiting, None
        if str(w.session.resolve_image(w.index)) != path:
            return
        v = self.verdict_of(path, solved=True)
        if not v.ok:
            self._status(v.text, 30_000)
        self.overlay.update()

    def doubtful_joints(self) -> list[Check]:
        """The joints of the photo on screen worth a check, worst first
        (:func:`core.photo.doubt.check_scores` of the figure, its alternatives)."""
        p = self.window.posing
        if not self.detected_points():
            return []
        key = (id(p), p.cset.version, p.x.tobytes(), len(p.hypotheses), p.hypothesis_index)
        if self._checks[0] != key:
            alts = [h.x for i, h in enumerate(p.hypotheses) if i != p.hypothesis_index]
            self._checks = (key, doubtful(check_scores(p.character, p.cset, p.x, alts)))
        return self._checks[1]

    def next_check(self) -> None:
        """Select the next doubtful joint, worst first; the status says why."""
        if self.window.index is None:
            self._status("Open a photo first (Ctrl+O)", 5000)
            return
        checks = self.doubtful_joints()
        if not self.detected_points():
            self._status(
                "Detect keypoints first (Ctrl+K): then Ctrl+J steps through the joints to check",
                8000,
            )
            return
        if not checks:
            self.checking = None
            self._status(
                "Nothing left to check: the detected joints are sure and agree with the figure",
                8000,
            )
            return
        names = [c.joint for c in checks]
        k = (names.index(self.checking) + 1) % len(names) if self.checking in names else 0
        c = checks[k]
        self.checking = c.joint
        self.window.posing.select_joint(c.joint)
        words = c.joint.replace("_", " ")
        self._status(
            f"Check the {words} ({k + 1} of {len(checks)} to check, worst first): {c.reason()}",
            15_000,
        )
        self.overlay.update()

    def detected_points(self) -> list[Point2D]:
        return [
            c for c in self.window.posing.cset if isinstance(c, Point2D) and c.source == D.SOURCE
        ]

    # ------------------------------------------------------------------ picking a person
    def arm_pick(self) -> None:
        w = self.window
        if w.index is None or str(w.session.resolve_image(w.index)) not in self.people:
            self._status("Detect keypoints on this photo first (Ctrl+K)", 8000)
            return
        self._picking = True
        self._status("Click on the person whose joints you want", 15_000)

    def pick_at(self, x: float, y: float) -> None:
        """The person at this pixel of the open photo becomes its points: one of the
        people detected when their torso is at the click, else the detection process
        looks around the click for the person it had missed
        (:func:`core.photo.find.person_at`)."""
        path = str(self.window.session.resolve_image(self.window.index))
        people = self.people.get(path) or []
        current = self.found[path].person if path in self.found else None
        known = known_person_at(people, (x, y), current)
        if known is not None:
            self.person[path] = next(k for k, p in enumerate(people) if p is known)
            self.apply(path)
            return
        if self._busy == path:
            self._status("Still detecting this photo: pick again when it is done", 8000)
            return
        k = next((k for k, p in enumerate(people) if p is current), None)
        self._at[path] = (float(x), float(y), k)
        item = self._item_of(path)
        if item is not None:
            self.enqueue([item])

    def eventFilter(self, obj, event) -> bool:
        if event.type() == QEvent.MouseButtonPress and event.button() == Qt.LeftButton:
            pos = self.window.photo.mapToScene(event.position().toPoint())
            if self._picking:
                self._picking = False
                try:
                    self.pick_at(pos.x(), pos.y())
                except PosetraceError as exc:
                    self.window.show_error(exc)
                return True  # the click picked a person; it edits nothing else
            self._enable_off_point(pos.x(), pos.y())
        return False

    def _enable_off_point(self, x: float, y: float) -> None:
        """A press on an off detected point switches it on (then the view drags it)."""
        radius = self.window.photo.scene_radius()
        best, dist = None, radius
        for c in self.detected_points():
            if c.enabled:
                continue
            d = ((c.target[0] - x) ** 2 + (c.target[1] - y) ** 2) ** 0.5
            if d <= dist:
                best, dist = c, d
        if best is not None:
            try:
                self.window.posing.set_enabled(best.id, True)  # one undoable edit
            except PosetraceError as exc:
                self.window.show_error(exc)
