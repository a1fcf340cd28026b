"""A drag's moves are solved in the window's drag process (app.workers.drag_solver): the
snapshot solved there is the move solved here, a stale answer is dropped, the window's
GUI thread solves nothing while the process answers, and a process that is starting or
dies leaves the drag solved on the GUI thread, the user's drag intact."""

from __future__ import annotations

import json
import os
import threading

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from core.annotate.background import drag_solve  # noqa: E402
from core.annotate.posing import Posing  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.geometry.camera import PinholeCamera  # noqa: E402
from core.resources import resource_path  # noqa: E402


@pytest.fixture
def clicked(ch, prior) -> Posing:
    """A photo with its 14 joints clicked where a standing-ish pose projects them."""
    p = Posing.for_image(ch, prior, 960, 1280)
    rng = np.random.default_rng(3)
    x = p.standing_pose() + rng.normal(0, 0.05, ch.n_pose) * (np.arange(ch.n_pose) >= 6)
    for n in PHOTO_JOINTS:
        p.set_point2d(n, p.camera.project(K.point_positions(ch, x, K.compile_points(ch, [n]))[0]))
    return p


def test_a_drag_solved_from_its_snapshot_is_the_move_solved_here(clicked, ch, prior):
    here = clicked
    there = Posing(ch, prior, type(here.cset).from_dict(here.cset.to_dict(), ch), here.x.copy())
    target = here.landmark_pixels()["left_wrist"] + np.array([25.0, -40.0])
    for p in (here, there):
        p.begin_drag("left_wrist")
    solved_here = here.drag_to(target)
    assert there.drag_to(target, solve=False) is None
    assert np.allclose(there.cset[there.constraint_on("left_wrist")].target, target)
    request = there.drag_request()
    answer = drag_solve(ch, prior, request)
    assert answer.iterations <= 8  # the bounded step of a mouse move
    assert np.allclose(answer.x, solved_here.x, atol=1e-8)
    assert there.offer_drag(request, answer)
    assert np.array_equal(there.x, answer.x)


def test_a_stale_drag_answer_is_dropped(clicked, ch, prior):
    p = clicked
    p.begin_drag("left_wrist")
    p.drag_to(p.landmark_pixels()["left_wrist"] + 30, solve=False)
    first = p.drag_request()
    answer = drag_solve(ch, prior, first)
    # the pose moved meanwhile (an earlier answer, an undo, a Tab): not this answer
    p.solve_move()
    assert not p.offer_drag(first, answer)
    # a later drag never takes an earlier drag's answer
    request = p.drag_request()
    p.end_drag()
    assert not p.offer_drag(request, drag_solve(ch, prior, request))  # no drag now
    p.begin_drag("left_wrist")
    assert not p.offer_drag(request, drag_solve(ch, prior, request))
    p.end_drag()
    assert p.drag_request() is None


# ---------------------------------------------------------------- the window
pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402


def _window_clicked(qtbot, ch, prior):
    from app.window.main_window import MainWindow

    win = MainWindow(ch, prior)
    qtbot.addWidget(win)
    win.resize(1300, 850)
    win.show()
    side = json.loads(resource_path("photos/mannequin_kick.json").read_text())
    win.sessions.open_photos([str(resource_path("photos/mannequin_kick.jpg"))])
    truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(
            n, cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
        )
    assert win.searches.wait(60_000)
    return win


@pytest.fixture
def gui_solves(monkeypatch):
    """Every Solver.solve made in this process, with the thread and whether a drag was on."""
    from core.solve.solver import Solver

    seen: list[str] = []
    original = Solver.solve

    def spy(self, *a, **k):
        seen.append(threading.current_thread().name)
        return original(self, *a, **k)

    monkeypatch.setattr(Solver, "solve", spy)
    return seen


def _wrist_to_mouse(win, mouse) -> float:
    at = win.photo.mapToScene(mouse)
    w = win.posing.landmark_pixels()["left_wrist"]
    return float(np.hypot(w[0] - at.x(), w[1] - at.y()))


def test_a_drag_in_the_window_is_solved_in_the_drag_process(qtbot, ch, prior, gui_solves):
    win = _window_clicked(qtbot, ch, prior)
    drags = win.drag_solver
    drags.start()
    qtbot.waitUntil(lambda: drags.ready, timeout=60_000)
    vp = win.photo.viewport()
    start = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()["left_wrist"]))
    end = start + QPoint(40, -50)
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
    n0, taken0, x0 = len(gui_solves), drags.taken, win.posing.x.copy()
    poses = 0
    for k in range(1, 21):
        before = win.posing.x.copy()
        QTest.mouseMove(vp, start + (end - start) * k / 20)
        qtbot.wait(15)
        poses += not np.array_equal(before, win.posing.x)
    qtbot.waitUntil(lambda: not drags.process.pending(), timeout=10_000)
    qtbot.wait(20)
    assert gui_solves[n0:] == [], "a mouse move was solved on the GUI thread"
    assert drags.taken - taken0 >= 5 and poses >= 5  # the pose followed during the drag
    assert not np.array_equal(win.posing.x, x0)
    # the moves folded together were solved too: the last answer is for the last target
    moved = _wrist_to_mouse(win, end)
    assert moved < 0.5 * _wrist_to_mouse(win, start) + 20, moved
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, end)
    assert gui_solves[n0:] == ["MainThread"]  # the release, solved in full here
    assert win.posing.dragging is None
    assert _wrist_to_mouse(win, end) <= moved + 1.0
    win.session.path = None
    win.stop_processes()


def test_until_the_drag_process_is_ready_or_if_it_dies_moves_are_solved_here(
    qtbot, ch, prior, gui_solves
):
    win = _window_clicked(qtbot, ch, prior)
    drags = win.drag_solver
    assert not drags.ready  # started on the first drag
    vp = win.photo.viewport()
    start = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()["left_wrist"]))
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
    n0 = len(gui_solves)
    for k in range(1, 4):
        QTest.mouseMove(vp, start + QPoint(5 * k, -5 * k))
    assert len(gui_solves) - n0 == 3  # starting: each move solved here at once
    qtbot.waitUntil(lambda: drags.ready, timeout=60_000)
    QTest.mouseMove(vp, start + QPoint(20, -20))
    qtbot.waitUntil(lambda: not drags.process.pending(), timeout=10_000)
    assert len(gui_solves) - n0 == 3 and drags.taken >= 1  # now there
    drags.process._proc.kill()  # the process dies in the middle of the drag
    drags.process._proc.wait()
    x = win.posing.x.copy()
    for k in range(5, 12):
        QTest.mouseMove(vp, start + QPoint(5 * k, -5 * k))
        qtbot.wait(30)
    assert not np.array_equal(win.posing.x, x)  # the pose still follows the mouse
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, start + QPoint(55, -55))
    assert win.posing.dragging is None and win.posing.can_undo()
    assert "error" not in win.statusBar().currentMessage().lower()
    win.session.path = None
    win.stop_processes()


def test_an_answer_that_arrives_after_shutdown_is_dropped(qtbot, ch, prior, clicked):
    """The reader thread may have queued a reply just before the window shut the process
    down (Quit, a test's teardown): it is dropped, not finished against nothing (it
    raised in the event loop once, in test_detect_app's teardown)."""
    from app.workers.search_worker import SearchWorker

    w = SearchWorker(ch, prior)
    done = []
    w.done.connect(lambda *a: done.append(a))
    w.start()
    qtbot.waitUntil(lambda: w.is_ready, timeout=60_000)
    clicked.begin_drag("left_wrist")
    w.submit("drag", clicked.drag_request())
    proc = w._proc
    w.shutdown()
    w._reply.emit(("ok", None, proc))  # what the reader thread had queued
    qtbot.wait(50)
    assert done == [] and w.pending() == 0
