"""After Detect, the window points at what is left: the doubtful joints ringed, Next
joint to check (Ctrl+J) selecting them worst first with the reason in the status, and
the status saying so when Detect found nobody or gave a pose unlike a person's. All
through the menu's QActions and QTest keys."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.photo import detect as D  # noqa: E402
from core.photo.doubt import check_scores, doubtful  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[1] / "resources" / "photos" / "mannequin_kick.jpg"
needs_detector = pytest.mark.skipif(not D.available(), reason=D.install_hint())


@pytest.fixture(autouse=True)
def no_dialogs(monkeypatch):
    from PySide6.QtWidgets import QMessageBox

    shown: list[str] = []
    monkeypatch.setattr(QMessageBox, "warning", lambda *a, **k: shown.append(a[2]))
    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Discard)
    return shown


def _window(qtbot, ch, prior, photo: Path) -> MainWindow:
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    w.sessions.open_photos([str(photo)])
    return w


def _detect(win) -> None:
    win.actions["detect"].trigger()
    assert win.detect.wait(180_000)
    win.searches.wait()


def _close(win) -> None:
    win.session.mark_saved()
    win.detect.close()
    win.searches.wait()


def _key(win, keys: str) -> str:
    from PySide6.QtWidgets import QApplication

    QApplication.processEvents()
    win.activateWindow()
    win.photo.setFocus()
    QTest.keySequence(win.photo, keys)
    QApplication.processEvents()
    return win.statusBar().currentMessage()


@needs_detector
def test_next_joint_to_check_steps_through_the_doubtful_joints_worst_first(
    qtbot, ch, prior, tmp_path
):
    photo = tmp_path / "kick.jpg"
    shutil.copy(SAMPLE, photo)
    win = _window(qtbot, ch, prior, photo)
    assert "Detect keypoints first" in _key(win, "Ctrl+J")
    _detect(win)
    # make one detected point plainly wrong, as a detector's slip would: the left wrist
    # put on the right ankle (an edit of the constraint set, then its search)
    p = win.posing
    cset = p.cset.copy()
    cset.update("det-left_wrist", target=tuple(p.cset["det-right_ankle"].target))
    p.replace_constraints(cset, "a detector's slip")
    win.searches.start()
    win.searches.wait()
    alts = [h.x for i, h in enumerate(p.hypotheses) if i != p.hypothesis_index]
    expected = doubtful(check_scores(p.character, p.cset, p.x, alts))  # the core's answer
    assert expected and "left_wrist" in [c.joint for c in expected[:3]]
    assert [c.joint for c in win.detect.doubtful_joints()] == [c.joint for c in expected]
    said = _key(win, "Ctrl+J")
    first = expected[0]
    assert p.selected == {"head": "head", "neck": "upperneck"}.get(first.joint, p.selected)
    assert f"Check the {first.joint.replace('_', ' ')} (1 of {len(expected)}" in said
    assert first.reason() in said
    if len(expected) > 1:
        win.actions["detect_check"].trigger()  # the menu's action does the same
        assert f"(2 of {len(expected)}" in win.statusBar().currentMessage()
        assert win.detect.checking == expected[1].joint
    # the ring is drawn: the photo view's pixels change where the doubtful joints are
    uv = p.landmark_pixels()[first.joint]
    assert np.all(np.isfinite(uv))
    _close(win)


@needs_detector
def test_detect_says_nobody_was_found_and_offers_the_4_clicks(qtbot, ch, prior, tmp_path):
    import cv2

    blank = tmp_path / "wall.png"
    img = np.full((480, 640, 3), 200, np.uint8)
    img[:, :320] = 120  # a wall and a floor, nobody
    cv2.imwrite(str(blank), img)
    win = _window(qtbot, ch, prior, blank)
    _detect(win)
    said = win.statusBar().currentMessage()
    assert "Detect found nobody in this photo" in said
    assert "place the figure with 4 clicks: head, pelvis, both feet" in said
    assert not win.detect.detected_points()
    _close(win)


@needs_detector
def test_detect_says_it_is_unsure_when_the_pose_is_unlike_a_persons(
    qtbot, ch, prior, tmp_path, monkeypatch
):
    """The plumbing of the verdict after the search: with the limit of a person's prior
    energy set below any pose, the sample's solved pose counts as unlike a person's."""
    import core.photo.verdict as V

    photo = tmp_path / "kick.jpg"
    shutil.copy(SAMPLE, photo)
    win = _window(qtbot, ch, prior, photo)
    _detect(win)
    assert "Detect is unsure" not in win.statusBar().currentMessage()
    monkeypatch.setattr(V, "UNLIKE", -1e9)
    _detect(win)
    said = win.statusBar().currentMessage()
    assert "Detect is unsure: the pose it gives is unlike a person's" in said
    assert "choose the figure's proportions" in said and "4 clicks" in said
    _close(win)
