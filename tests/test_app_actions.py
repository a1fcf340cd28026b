"""Every action of the window, triggered the way Qt triggers it.

:func:`test_every_action_does_something_observable` enumerates every QAction a
person can reach (the menu bar with its submenus, the toolbar, and the context menus,
opened by a right-click as a user does), triggers each one through Qt on a window with
no photo and on one with a photo (14 clicks, a pin, undo and redo available), with the
dialogs answered by :func:`answer_for`, and checks that each one did something a
person can see: the session or the pose changed, a file was written, a message was
shown, a dialog asked, the window changed.  No action may raise (exceptions in slots
and Qt warnings are caught) and none may be silent.  A new action is covered without
being listed here; a new kind of dialog gets a clear failure saying what to add to
:func:`answer_for`.  :func:`test_every_shortcut_reaches_its_action` presses each
action's keys on the window.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt, QtMsgType, qInstallMessageHandler  # noqa: E402
from PySide6.QtGui import QAction, QContextMenuEvent  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QApplication, QDockWidget, QToolBar, QWidgetAction  # noqa: E402

from app.window.main_window import MainWindow, menu_actions  # noqa: E402
from core.annotate.session import Session  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.geometry.camera import PinholeCamera  # noqa: E402
from core.resources import resource_path  # noqa: E402

SAMPLE = resource_path("photos/mannequin_kick.jpg")

#: Qt messages of the offscreen platform that say nothing about posetrace
BENIGN_QT = ("propagateSizeHints", "QFont::", "Cannot create window: no screens")


def truth_clicks(ch) -> dict[str, np.ndarray]:
    """The sample photo's 14 joints where they are (its sidecar holds the true pose)."""
    side = json.loads(SAMPLE.with_suffix(".json").read_text())
    x, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    return {
        n: cam.project(K.point_positions(ch, x, K.compile_points(ch, [n]))[0]) for n in PHOTO_JOINTS
    }


class Files:
    """What the dialogs answer with: real photos, a saved session, a constraint set,
    detector keypoints, a folder of photos, and where files are written."""

    def __init__(self, root: Path, ch, prior) -> None:
        self.root = root
        self.photos = root / "photos"
        self.photos.mkdir()
        self.photo = self.photos / "kick.jpg"
        shutil.copy(SAMPLE, self.photo)
        self.other = self.photos / "kick_again.jpg"  # a second photo to open
        shutil.copy(SAMPLE, self.other)
        self.moved = root / "moved" / "kick.jpg"  # where the photo "moved" to
        self.moved.parent.mkdir()
        shutil.copy(SAMPLE, self.moved)
        self.out = root / "out"  # everything the actions write
        self.out.mkdir()
        # the photo state: a saved session with 14 clicks and a pin
        s = Session.new(ch)
        s.add_images([self.photo])
        from core.annotate.posing import Posing

        p = Posing(ch, prior, s.constraint_set(0, ch))
        for n, uv in truth_clicks(ch).items():
            p.set_point2d(n, uv)
        p.pin("left_toe")
        px = truth_clicks(ch)
        leg = [px["left_hip"] + (px["left_knee"] - px["left_hip"]) * t / 10 for t in range(10)]
        leg += [px["left_knee"] + (px["left_ankle"] - px["left_knee"]) * t / 10 for t in range(11)]
        p.sketch_limb([tuple(q) for q in leg], "left_leg")  # for Pose > Last limb sketch is
        s.update_item(0, constraints=p.cset.to_dict(), pose=list(p.x), status="posed")
        self.session = root / "session.json"
        s.save(self.session)
        self.pristine = root / "pristine.json"  # each reset starts from this copy
        shutil.copy(self.session, self.pristine)
        self.other_session = root / "other_session.json"
        s.save(self.other_session)
        s.path = self.session
        self.constraints = root / "constraints.json"
        p.save_constraints(self.constraints)
        # OpenPose BODY_25 keypoints for the photo (its file name matches)
        order = ["nose", "neck", "right_shoulder", "right_elbow", "right_wrist"]
        order += ["left_shoulder", "left_elbow", "left_wrist", "mid_hip", "right_hip"]
        order += ["right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle"]
        px = p.landmark_pixels()
        flat = []
        for name in order + [None] * 10:
            flat += [*map(float, px[name]), 0.9] if name in px else [0.0, 0.0, 0.0]
        self.keypoints = root / "kick_keypoints.json"
        self.keypoints.write_text(
            json.dumps({"version": 1.3, "people": [{"pose_keypoints_2d": flat}]})
        )

    def written(self) -> dict[str, float]:
        return {str(p): p.stat().st_mtime_ns for p in self.out.rglob("*") if p.is_file()}


def answer_for(files: Files):
    """The answerer of every dialog in these tests (a person who says yes to the
    file dialogs, keeps the value offered plus a little, and cancels questions)."""

    def answer(ask):
        kind, title = ask.kind, ask.title.lower()
        if kind == "open_files":
            return [str(files.other)]
        if kind == "open_file":
            if "image" in str(ask.options).lower():  # Locate photo…
                return str(files.moved)
            if "session" in str(ask.options).lower():
                return str(files.other_session)
            if "keypoint" in title:
                return str(files.keypoints)
            if "constraint" in title:
                return str(files.constraints)
        if kind == "open_folder":
            return str(files.photos if "open" in title and "export" not in title else files.out)
        if kind == "save_file":
            return str(files.out / Path(ask.default or "file").name)
        if kind == "number":
            lo, hi, _ = ask.extra
            return min(hi, max(lo, float(ask.default) * 1.5 + 0.1))
        if kind == "text":
            return f"{ask.default}x"
        if kind == "item":
            return ask.options[1] if len(ask.options) > 1 else ask.options[0]
        if kind == "question":
            return "cancel" if "cancel" in ask.options else "no"
        if kind == "menu":
            return None
        raise AssertionError(
            f"tests/test_app_actions.py: no answer for a {kind} dialog {ask.title!r}: "
            "add one to answer_for()"
        )

    return answer


class Observer:
    """Records what a person could see of an action: status-bar messages (connected
    to the status bar), dialogs (the seam's log), and snapshots of the models, the
    files written and the window's pixels."""

    def __init__(self, win: MainWindow, files: Files, script) -> None:
        self.win, self.files, self.script = win, files, script
        self.messages: list[str] = []
        win.statusBar().messageChanged.connect(lambda m: m and self.messages.append(m))

    def state(self) -> dict:
        w = self.win
        return {
            "session": json.dumps(w.session.to_dict(), sort_keys=True),
            "session_path": str(w.session.path),
            "index": w.index,
            "constraints": json.dumps(w.posing.cset.to_dict(), sort_keys=True),
            "pose": w.posing.x.tobytes(),
            "alternative": w.posing.hypothesis_index,
            "tool": w.photo.tool,
            "limb": w.limb_choice,
            "visible": [d.isVisible() for d in w.findChildren(QDockWidget)]
            + [b.isVisible() for b in w.findChildren(QToolBar)],
            "files": self.files.written(),
        }

    def pixels(self) -> bytes:
        QApplication.processEvents()
        img = self.win.grab().toImage()
        return bytes(img.constBits())


class QtWarnings:
    """Qt warnings (and worse) while an action runs: posetrace must cause none."""

    def __init__(self) -> None:
        self.seen: list[str] = []

    def __enter__(self):
        def handler(mode, context, message):
            if mode != QtMsgType.QtDebugMsg and mode != QtMsgType.QtInfoMsg:
                if not any(b in message for b in BENIGN_QT):
                    self.seen.append(message)

        self._old = qInstallMessageHandler(handler)
        return self

    def __exit__(self, *exc):
        qInstallMessageHandler(self._old)


def dialog_fits_the_screen(ask) -> None:
    """The real dialog a person would get for ``ask`` (made by the seam, shown,
    measured, closed) lies within the screen's work area and is no taller than 768
    px: F1's was 1438 px high, its OK button off a 1080 px screen."""
    from app.window import dialogs as seam

    d = seam.build(ask)
    d.show()
    QApplication.processEvents()
    try:
        area, frame = d.screen().availableGeometry(), d.frameGeometry()
        assert frame.height() <= 768 and area.contains(frame), (
            f"the {ask.kind} dialog {ask.title!r} is {frame.width()}x{frame.height()} at "
            f"{frame.x()},{frame.y()}: not within the screen's {area.width()}x{area.height()}"
        )
    finally:
        d.close()
        d.deleteLater()


def make_window(qtbot, ch, prior) -> MainWindow:
    w = MainWindow(ch, prior)  # at its first size: within the screen
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    return w


def set_state(win: MainWindow, state: str, files: Files) -> None:
    """``none``: an empty session; ``photo``: the saved session reopened, then one
    more edit and its undo (so Undo and Redo both have something to do)."""
    win.worker.cancel()
    if state == "none":
        win.sessions.set_session(Session.new(win.character))
    else:
        shutil.copy(files.pristine, files.session)  # an action may have saved over it
        win.sessions.set_session(Session.load(files.session, win.character))
        p = win.posing
        uv = p.landmark_pixels()["head"]
        p.set_point2d("head", uv + [3.0, 0.0])
        p.set_point2d("head", uv + [6.0, 0.0])
        p.undo()
        win.sessions.store_current()
    win.set_tool("drag")
    win.limb_choice = None
    win.worker.cancel()  # the opened photo's search for alternatives: not waited for
    shutil.rmtree(files.out)
    files.out.mkdir()
    QApplication.processEvents()


def screen(win: MainWindow, name: str) -> QPoint:
    return win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()[name]))


def context_menu_openers(win: MainWindow) -> dict:
    """How a user opens each context menu: right-clicks on a clicked body point, an
    unclicked one, a pinned one, a photo in the list and a constraint in the list."""

    def right_click_point(name):
        def do():
            QTest.mouseClick(win.photo.viewport(), Qt.RightButton, Qt.NoModifier, screen(win, name))

        return do

    def context_event(view, pos):
        def do():
            vp = view.viewport()
            ev = QContextMenuEvent(QContextMenuEvent.Mouse, pos, vp.mapToGlobal(pos))
            QApplication.sendEvent(vp, ev)

        return do

    out = {"unclicked point (right hand)": right_click_point("right_hand")}
    p = win.posing
    if p.constraint_on("left_wrist"):
        out["clicked point (left wrist)"] = right_click_point("left_wrist")
    if any(c.kind == "fixed" and c.point == "left_toe" for c in p.cset):
        out["pinned point (left toe)"] = right_click_point("left_toe")
    if win.photos.model().rowCount():
        out["photo list"] = context_event(
            win.photos, win.photos.visualRect(win.photos.model().index(0)).center()
        )
    tree = win.constraints
    if tree.topLevelItemCount():
        out["constraint list"] = context_event(
            tree, tree.visualItemRect(tree.topLevelItem(0)).center()
        )
    return out


def bar_actions(win: MainWindow) -> dict[tuple[str, str], QAction]:
    """The menu bar's actions (submenus included) and the toolbars', by (where, text)."""
    out: dict[tuple[str, str], QAction] = {}
    for where, a in menu_actions(win.menuBar()):
        out.setdefault((where, a.text()), a)
    known = {id(a) for a in out.values()}
    for bar in win.findChildren(QToolBar):
        for a in bar.actions():
            if not a.isSeparator() and not isinstance(a, QWidgetAction) and id(a) not in known:
                out[(f"toolbar {bar.windowTitle()}", a.text())] = a
    return out


def reachable_actions(win: MainWindow, script) -> list[tuple[str, str, str | None]]:
    """Every action a person can reach, as (where, text, context menu or None): the
    menu bar and the toolbars, and the entries of each context menu (opened by its
    right-click; entries that are menu-bar actions are not repeated)."""
    bar = bar_actions(win)
    out = [(where, text, None) for where, text in bar]
    known = {id(a) for a in bar.values()}
    for where, opener in context_menu_openers(win).items():
        menus = []
        script.answer("menu", lambda ask, m=menus: m.append(ask.extra) or None)
        opener()
        assert menus, f"right-click on the {where} opened no menu"
        for a in menus[0].actions():
            if not a.isSeparator() and id(a) not in known:
                out.append((f"context menu of the {where}", a.text(), where))
    # nothing the window owns is out of a person's reach
    for a in win.findChildren(QAction):
        if a.parent() is win and not a.isSeparator() and a.menu() is None:
            assert id(a) in known, (
                f"action {a.text()!r} is in no menu: every action must be in a menu, "
                "the toolbar or a context menu"
            )
    return out


def trigger(win, where, text, menu, script) -> QAction | None:
    """Trigger through Qt: the window's action (found afresh: a window may have been
    replaced), or a context menu's entry chosen as a user does (the menu opened by
    its right-click, the entry clicked).  Returns the menu-bar action, if any."""
    if menu is None:
        action = bar_actions(win)[(where, text)]
        if action.isEnabled():
            action.trigger()
        return action
    open_menu = context_menu_openers(win)[menu]  # the menu made afresh, as a user opens it

    def choose(ask):
        for a in ask.extra.actions():
            if a.text() == text:
                a.trigger()
                return a
        raise AssertionError(f"the context menu no longer has {text!r}")

    script.answer("menu", choose)
    open_menu()
    return None


def observable(before: dict, after: dict, msgs: list, asked: list, px: tuple) -> list[str]:
    seen = [k for k in before if before[k] != after[k]]
    if msgs:
        seen.append(f"message {msgs[-1]!r}")
    if asked:
        seen.append(f"dialog {asked[-1].kind} {asked[-1].title!r}")
    if px[0] != px[1]:
        seen.append("the window's pixels")
    return seen


@pytest.mark.parametrize("state", ["none", "photo"])
def test_every_action_does_something_observable(qtbot, ch, prior, tmp_path, dialogs, state):
    files = Files(tmp_path, ch, prior)
    dialogs.auto = answer_for(files)
    dialogs.inspect = dialog_fits_the_screen  # every dialog an action opens
    win = make_window(qtbot, ch, prior)
    set_state(win, state, files)
    actions = reachable_actions(win, dialogs)
    assert len(actions) >= 40, actions
    silent, raised, disabled, done = [], [], [], []
    excepthook_seen = []
    old_hook = sys.excepthook
    sys.excepthook = lambda *exc: excepthook_seen.append(exc)
    try:
        for where, text, menu in actions:
            if not win.isVisible():  # Quit closed it: a new window
                win = make_window(qtbot, ch, prior)
            set_state(win, state, files)
            name = f"{where} > {text}"
            if menu is None and not bar_actions(win)[(where, text)].isEnabled():
                disabled.append(name)
                continue
            obs = Observer(win, files, dialogs)
            before, px0 = obs.state(), obs.pixels()
            n_asked = len(dialogs.asked)
            with qtbot.capture_exceptions() as exceptions, QtWarnings() as warnings:
                excepthook_seen.clear()
                trigger(win, where, text, menu, dialogs)
                QApplication.processEvents()
            if exceptions or excepthook_seen or warnings.seen:
                raised.append(f"{name}: {exceptions or excepthook_seen} {warnings.seen}")
                continue
            after = obs.state() if win.isVisible() else {**before, "visible": ["closed"]}
            px1 = obs.pixels() if win.isVisible() else b""
            seen = observable(before, after, obs.messages, dialogs.asked[n_asked:], (px0, px1))
            (done if seen else silent).append(f"{name}: {', '.join(map(str, seen))}")
    finally:
        sys.excepthook = old_hook
        if win is not None and win.isVisible():
            win.session.path = None
            win.session.mark_saved()  # closing asks nothing
            win.stop_processes()
    print(f"\n{state}: {len(done)} actions did something\n" + "\n".join(done))
    assert not raised, "actions that raised or made Qt warn:\n" + "\n".join(raised)
    assert not silent, "actions that did nothing a person can see:\n" + "\n".join(silent)
    if state == "photo":  # with a photo, undo history and a pin, everything is enabled
        assert not disabled, f"disabled with a photo open: {disabled}"


def test_every_shortcut_reaches_its_action(qtbot, ch, prior, tmp_path, dialogs):
    """Each key a menu shows, pressed on the window (the photo has the focus), triggers
    that action once; no key is taken by two actions."""
    files = Files(tmp_path, ch, prior)
    dialogs.auto = answer_for(files)
    win = make_window(qtbot, ch, prior)
    keys: dict[str, str] = {}
    for _, a in menu_actions(win.menuBar()):
        for k in a.shortcuts():
            text = k.toString()
            assert text not in keys, f"{text} is the key of both {keys[text]!r} and {a.text()!r}"
            keys[text] = a.text()
    assert len(keys) >= 25
    hits: dict[str, int] = {}

    def count(w):
        for _, a in menu_actions(w.menuBar()):
            text = a.text()
            a.triggered.connect(lambda checked=False, t=text: hits.update({t: hits.get(t, 0) + 1}))

    count(win)
    missed = []
    for key, text in keys.items():
        if not win.isVisible():  # Ctrl+Q closed it
            win = make_window(qtbot, ch, prior)
            count(win)
        set_state(win, "photo", files)
        hits.clear()
        win.activateWindow()
        win.photo.setFocus()
        with qtbot.capture_exceptions() as exceptions, QtWarnings() as warnings:
            QTest.keySequence(win.photo, key)
            QApplication.processEvents()
        assert not exceptions and not warnings.seen, (key, text, exceptions, warnings.seen)
        if hits != {text: 1}:
            missed.append(f"{key} ({text}): triggered {hits or 'nothing'}")
    if win.isVisible():
        win.session.mark_saved()  # closing asks nothing
        win.stop_processes()
    assert not missed, "keys that did not reach their action:\n" + "\n".join(missed)
