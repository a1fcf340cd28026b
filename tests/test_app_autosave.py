"""The autosave as the user meets it: work discarded on quitting, or a recovery declined,
takes its autosave with it (the next open asks nothing); a crash leaves it, and the
next open offers it."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.annotate.session import Session  # noqa: E402


@pytest.fixture
def photo(tmp_path):
    p = tmp_path / "photo.png"
    cv2.imwrite(str(p), np.full((640, 480, 3), 170, np.uint8))
    return p


def _window(qtbot, ch, prior) -> MainWindow:
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1200, 800)
    w.show()
    qtbot.waitExposed(w)
    return w


def _saved_session(qtbot, ch, prior, dialogs, photo, tmp_path):
    """A window with the photo opened and the session saved as s.json (File menu)."""
    w = _window(qtbot, ch, prior)
    dialogs.answer("open_files", [str(photo)])
    w.actions["open"].trigger()
    path = tmp_path / "s.json"
    dialogs.answer("save_file", str(path))
    w.actions["save"].trigger()
    assert w.session.path == path and not w.session.dirty
    return w, path


def _drag_head(qtbot, w: MainWindow) -> None:
    """The head dragged 40 px on the photo with the mouse; the session takes the edit."""
    uv = w.posing.landmark_pixels()["head"]
    vp = w.photo.viewport()
    a = w.photo.mapFromScene(QPointF(*uv))
    b = w.photo.mapFromScene(QPointF(uv[0] + 40.0, uv[1]))
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    for k in range(1, 6):
        QTest.mouseMove(vp, a + (b - a) * k / 5)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)
    qtbot.waitUntil(lambda: w.session.dirty, timeout=5000)  # stored after a rest


def _autosaved(qtbot, w: MainWindow, path) -> None:
    """The window's autosave timer, run sooner than its 20 s, writes the autosave."""
    w.sessions.autosave_timer.start(50)
    qtbot.waitUntil(lambda: Session.autosave_path(path).exists(), timeout=5000)


def _crash(w: MainWindow) -> None:
    """The process dies: nothing of closing runs (no question, no cleanup)."""
    w.sessions.autosave_timer.stop()
    w.sessions.store_timer.stop()
    w.stop_processes()


def _questions(dialogs, since: int) -> list[str]:
    return [a.title for a in dialogs.asked[since:] if a.kind == "question"]


def test_discard_on_quit_removes_the_autosave(qtbot, ch, prior, dialogs, photo, tmp_path):
    w, path = _saved_session(qtbot, ch, prior, dialogs, photo, tmp_path)
    saved = path.read_text()
    _drag_head(qtbot, w)
    _autosaved(qtbot, w, path)
    dialogs.answer("question", "discard", title="Unsaved")
    w.actions["quit"].trigger()
    assert not w.isVisible()
    assert not Session.autosave_path(path).exists()  # the discarded work is gone
    assert path.read_text() == saved
    w2 = _window(qtbot, ch, prior)
    n = len(dialogs.asked)
    dialogs.answer("open_file", str(path))
    w2.actions["open_session"].trigger()  # an unanswered "Recover?" would fail here
    assert _questions(dialogs, n) == [] and len(w2.session.items) == 1
    assert not w2.session.dirty and not w2.posing.cset.to_dict()["constraints"]
    w2.stop_processes()


def test_a_saved_session_emptied_of_its_photos_asks_before_quitting(
    qtbot, ch, prior, dialogs, photo, tmp_path
):
    w, path = _saved_session(qtbot, ch, prior, dialogs, photo, tmp_path)
    dialogs.answer("question", "yes", title="Remove photo")
    w.actions["remove_photo"].trigger()
    assert not w.session.items and w.session.dirty
    _autosaved(qtbot, w, path)
    dialogs.answer("question", "discard", title="Unsaved")
    w.actions["quit"].trigger()
    assert _questions(dialogs, 0)[-1] == "Unsaved changes" and not w.isVisible()
    assert not Session.autosave_path(path).exists()
    assert len(Session.load(path, ch).items) == 1  # the file as saved


def test_a_crash_keeps_the_autosave_and_no_to_recover_removes_it(
    qtbot, ch, prior, dialogs, photo, tmp_path
):
    w, path = _saved_session(qtbot, ch, prior, dialogs, photo, tmp_path)
    _drag_head(qtbot, w)
    _autosaved(qtbot, w, path)
    _crash(w)
    auto = Session.autosave_path(path)
    assert auto.exists()
    w2 = _window(qtbot, ch, prior)
    # Cancel (or closing the question) opens nothing and keeps the autosave
    dialogs.answer("open_file", str(path))
    dialogs.answer("question", "cancel", title="Recover")
    w2.actions["open_session"].trigger()
    assert auto.exists() and not w2.session.items
    # No: the saved file is opened and the autosave deleted
    dialogs.answer("open_file", str(path))
    dialogs.answer("question", "no", title="Recover")
    w2.actions["open_session"].trigger()
    assert not auto.exists()
    assert len(w2.session.items) == 1 and not w2.session.dirty
    assert not w2.posing.cset.to_dict()["constraints"]  # the saved state, not the drag
    n = len(dialogs.asked)
    w3 = _window(qtbot, ch, prior)
    dialogs.answer("open_file", str(path))
    w3.actions["open_session"].trigger()
    assert _questions(dialogs, n) == []  # not offered again
    for x in (w2, w3):
        x.stop_processes()


def test_recovered_work_discarded_on_quit_takes_its_autosave(
    qtbot, ch, prior, dialogs, photo, tmp_path
):
    w, path = _saved_session(qtbot, ch, prior, dialogs, photo, tmp_path)
    _drag_head(qtbot, w)
    _autosaved(qtbot, w, path)
    _crash(w)
    w2 = _window(qtbot, ch, prior)
    dialogs.answer("open_file", str(path))
    dialogs.answer("question", "yes", title="Recover")
    w2.actions["open_session"].trigger()
    assert w2.session.dirty and w2.posing.cset.to_dict()["constraints"]
    dialogs.answer("question", "discard", title="Unsaved")
    w2.actions["quit"].trigger()
    assert not w2.isVisible() and not Session.autosave_path(path).exists()
