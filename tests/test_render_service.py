"""The render thread (app.workers.render_service): calls wait and return or raise, queued
frames of one key are replaced by newer ones, and while the user drags in the window
the 3D view's and the camera view's frames are made there, never on the GUI thread."""

from __future__ import annotations

import os
import threading
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.workers.render_service import RenderService  # noqa: E402


def test_call_returns_the_result_on_the_render_thread_and_raises_its_error(qapp):
    svc = RenderService()
    try:
        main = threading.current_thread()
        where = svc.call(threading.current_thread)
        assert where is not main and where.name == "render"
        with pytest.raises(ZeroDivisionError):
            svc.call(lambda: 1 / 0)
        assert svc.call(lambda: 41 + 1) == 42  # the thread survives an error
    finally:
        svc.shutdown()


def test_a_newer_frame_of_the_same_key_replaces_one_not_started(qapp, qtbot):
    svc = RenderService()
    gate = threading.Event()
    ran, got = [], []
    try:
        svc.submit("block", gate.wait, lambda res, ms: None)  # holds the thread
        for i in range(5):
            svc.submit("view", lambda i=i: ran.append(i) or i, lambda res, ms: got.append(res))
        svc.submit("other", lambda: "b", lambda res, ms: got.append(res))
        gate.set()
        assert svc.wait_idle(10)
        assert ran == [4]  # 0-3 were replaced while queued
        assert got == [4, "b"]  # delivered on the GUI thread, in order
    finally:
        svc.shutdown()


def test_a_submitted_frames_error_is_delivered_not_raised(qapp):
    svc = RenderService()
    got = []
    try:
        svc.submit("k", lambda: 1 / 0, lambda res, ms: got.append(res))
        assert svc.wait_idle(10)
        assert len(got) == 1 and isinstance(got[0], ZeroDivisionError)
    finally:
        svc.shutdown()


def test_while_dragging_no_frame_is_rendered_on_the_gui_thread(qtbot, monkeypatch):
    """14 clicks, the camera view on, a drag of 30 mouse moves: every render during the
    drag ran on the render thread, both views got new frames, and after the release
    the still frames are full size again."""
    from app.render import render3d
    from app.window.bench import sample_window_clicked

    app, win = sample_window_clicked()
    qtbot.addWidget(win)
    gui = threading.current_thread()
    where: list[tuple[str, bool]] = []
    original = render3d.SkeletonRenderer.render

    def spy(self, *a, **k):
        where.append((threading.current_thread().name, win.posing.dragging is not None))
        return original(self, *a, **k)

    monkeypatch.setattr(render3d.SkeletonRenderer, "render", spy)
    win.posing_tools.actions["camera_view"].trigger()
    overlay = win.posing_tools.camera_view
    assert overlay.item.isVisible()
    vp = win.photo.viewport()
    start = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()["left_wrist"]))
    frames3d, frames_cam = len(win.view3d.frame_ms), len(overlay.frame_ms)
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
    n0 = len(where)
    for k in range(30):
        QTest.mouseMove(vp, start + QPoint(2 * k, -2 * k))
        app.processEvents()
        time.sleep(0.01)
    during = where[n0:]
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, start + QPoint(58, -58))
    app.processEvents()
    assert during, "no frame was rendered while dragging"
    assert all(name == "render" for name, _ in during), during
    assert gui.name not in {name for name, _ in during}
    assert len(win.view3d.frame_ms) > frames3d and len(overlay.frame_ms) > frames_cam
    qtbot.waitUntil(lambda: not win.view3d._small and not overlay._small, timeout=10_000)
    win.searches.wait(60_000)
    win.session.path = None
    win.stop_processes()
