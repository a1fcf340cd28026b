"""The window, headless (QT_QPA_PLATFORM=offscreen): the user's mouse and keys reach
the models, and what the models say is shown."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.annotate.session import Session  # noqa: E402
from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.prior.sample import sample_poses  # noqa: E402
from core.solve.constraints import DEFAULT_SIGMA  # noqa: E402


@pytest.fixture
def photo(tmp_path):
    img = np.full((1280, 960, 3), 190, np.uint8)
    cv2.rectangle(img, (100, 900), (860, 1200), (120, 160, 120), -1)
    p = tmp_path / "photo.png"
    cv2.imwrite(str(p), img)
    return p


@pytest.fixture
def win(qtbot, ch, prior, photo, dialogs):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    dialogs.answer("open_files", [str(photo)])
    w.actions["open"].trigger()
    yield w
    w.searches.wait()


def _truth_pixels(posing, ch, prior, seed: int) -> dict:
    """Where a natural pose, standing where the default camera looks, has its body
    points in the photo: the clicks of a perfect user."""
    x = sample_poses(prior, ch, 1, random_state=seed).X[0].copy()
    x[[0, 2]] = posing.standing_pose()[[0, 2]]
    return posing.landmark_pixels(x)


def _screen(win, pixel) -> QPoint:
    return win.photo.mapFromScene(QPointF(*pixel))


def _drag(win, a, b, steps=8):
    vp = win.photo.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    for k in range(1, steps + 1):
        QTest.mouseMove(vp, a + (b - a) * k / steps)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)


def _open(win, dialogs, *paths):
    """File > Open photos…, the dialog answered with ``paths``."""
    dialogs.answer("open_files", [str(p) for p in paths])
    win.actions["open"].trigger()


def _click_photo(win, row: int) -> None:
    """A click on a photo in the Photos list."""
    vp = win.photos.viewport()
    rect = win.photos.visualRect(win.photos.model().index(row))
    QTest.mouseClick(vp, Qt.LeftButton, Qt.NoModifier, rect.center())
    assert win.index == row


def test_opening_a_photo_makes_a_session_item(win, photo):
    assert len(win.session.items) == 1 and win.index == 0
    assert win.posing.camera.width == 960 and win.posing.camera.height == 1280
    rows = win.photos.model()
    assert rows.rowCount() == 1 and "photo.png" in rows.index(0).data()


def test_dragging_a_joint_moves_it_and_undo_takes_it_back(win):
    p = win.posing
    start = p.landmark_pixels()["left_wrist"]
    a = _screen(win, start)
    b = a + QPoint(0, -90)
    _drag(win, a, b)
    assert len(p.cset) == 1
    c = next(iter(p.cset))
    assert c.kind == "point2d" and c.point == "left_wrist"
    target = win.photo.mapToScene(b)
    assert np.linalg.norm(np.asarray(c.target) - [target.x(), target.y()]) < 1e-6
    assert np.linalg.norm(p.landmark_pixels()["left_wrist"] - c.target) < 1.0
    assert win.constraints.topLevelItemCount() == 1
    win.actions["undo"].trigger()
    assert len(win.posing.cset) == 0 and win.constraints.topLevelItemCount() == 0
    assert np.linalg.norm(win.posing.landmark_pixels()["left_wrist"] - start) < 1e-6
    win.actions["redo"].trigger()
    assert len(win.posing.cset) == 1


def test_pin_direction_and_sketch_tools(win):
    p = win.posing
    px = p.landmark_pixels()
    win.tool_actions["pin"].trigger()
    QTest.mouseClick(
        win.photo.viewport(), Qt.LeftButton, Qt.NoModifier, _screen(win, px["right_ankle"])
    )
    assert [c.kind for c in p.cset] == ["fixed"]
    win.tool_actions["direction"].trigger()
    a = _screen(win, win.posing.landmark_pixels()["left_elbow"])
    _drag(win, a, a + QPoint(40, -10))
    assert [c.kind for c in win.posing.cset] == ["fixed", "orientation2d"]
    win.tool_actions["limb"].trigger()
    px = win.posing.landmark_pixels()
    pts = [_screen(win, px[n]) for n in ("right_shoulder", "right_elbow", "right_wrist")]
    pts = [pts[0] + (pts[1] - pts[0]) * t / 10 for t in range(10)] + [
        pts[1] + (pts[2] - pts[1]) * t / 10 for t in range(11)
    ]
    vp = win.photo.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, pts[0])
    for q in pts[1:]:
        QTest.mouseMove(vp, q)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, pts[-1])
    sk = win.posing.cset.sketches
    assert len(sk) == 1 and sk[0]["kind"] == "limb" and sk[0]["limb"] == "right_arm"


def _type_sigma(win, cid: str, text: str) -> None:
    """Double-click a constraint's sigma, type ``text``, press Enter."""
    from PySide6.QtCore import QEvent
    from PySide6.QtWidgets import QApplication, QLineEdit

    QApplication.sendPostedEvents(None, QEvent.DeferredDelete)  # the last editor is gone
    tree = win.constraints
    rect = tree.visualRect(tree.indexFromItem(tree.row(cid), 2))
    QTest.mouseClick(tree.viewport(), Qt.LeftButton, Qt.NoModifier, rect.center())
    QTest.mouseDClick(tree.viewport(), Qt.LeftButton, Qt.NoModifier, rect.center())
    editors = [e for e in tree.viewport().findChildren(QLineEdit) if e.isVisible()]
    assert len(editors) == 1, "double-click on a sigma opens one editor"
    editor = editors[0]
    editor.selectAll()
    QTest.keyClicks(editor, text)
    QTest.keyClick(editor, Qt.Key_Return)
    for _ in range(3):  # the editor commits, then the queued edit runs
        QApplication.processEvents()


def test_a_refused_sigma_is_shown_and_nothing_changes(win):
    p = win.posing
    cid = p.set_point2d("head", (480.0, 300.0))
    _type_sigma(win, cid, "abc")
    assert "not a number" in win.last_error
    assert p.cset[cid].default_sigma and p.cset[cid].sigma_value == DEFAULT_SIGMA["point2d"]
    # the value that stands
    assert win.constraints.row(cid).text(2) == f"{DEFAULT_SIGMA['point2d']:g}"
    _type_sigma(win, cid, "-4")
    assert "sigma" in win.last_error
    assert win.posing.cset[cid].sigma_value == DEFAULT_SIGMA["point2d"]
    assert win.posing.cset[cid].default_sigma
    _type_sigma(win, cid, "6")
    assert win.posing.cset[cid].sigma == 6.0
    assert win.constraints.row(cid).text(2) == "6"


def test_background_search_offers_alternatives(qtbot, win, ch, prior):
    px = _truth_pixels(win.posing, ch, prior, seed=11)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n])
    win.searches.start()
    assert win.searches.wait()
    qtbot.waitUntil(lambda: win.sessions.searches_done >= 1, timeout=20_000)
    assert win.posing.hypotheses
    if len(win.posing.hypotheses) > 1:
        i = win.posing.hypothesis_index
        win.actions["next"].trigger()
        assert win.posing.hypothesis_index == (i + 1) % len(win.posing.hypotheses)
        assert "alternative" in win.energy_label.text()


def test_3d_view_shows_the_pose(win):
    img = win.view3d.render_image()
    assert img.ndim == 3 and img.shape[2] == 3
    if win.view3d._fallback is not None:  # then the window draws lines: still checked below
        from app.render.render3d import SkeletonRenderer

        with pytest.raises(RuntimeError):  # the fallback is only for a machine without GL
            SkeletonRenderer(win.character, 64, 64).render(win.posing.x, win.view3d.orbit)
    before = img.copy()
    win.posing.set_point2d("left_wrist", win.posing.landmark_pixels()["left_wrist"] - [0, 200])
    after = win.view3d.render_image()
    assert after.std() > 1.0  # not blank
    assert np.abs(after.astype(int) - before.astype(int)).sum() > 0  # the pose changed it


def test_export_and_session_round_trip(tmp_path, qtbot, win, ch, prior, photo, dialogs):
    from core.mocap.bvh import read_bvh

    win.posing.set_point2d("head", (480.0, 300.0))
    dialogs.answer("save_file", str(tmp_path / "pose"))  # no suffix typed: .bvh is added
    win.actions["export"].trigger()
    assert read_bvh(tmp_path / "pose.bvh").frames.shape[0] == 1
    s = tmp_path / "s.json"
    dialogs.answer("save_file", str(s))
    win.actions["save"].trigger()
    assert not win.session.dirty and win.session.path == s
    loaded = Session.load(s, ch)
    assert loaded.items[0].pose is not None
    assert loaded.items[0].constraints["constraints"][0]["point"] == "head"
    w2 = MainWindow(ch, prior)
    qtbot.addWidget(w2)
    dialogs.answer("open_file", str(s))
    w2.actions["open_session"].trigger()
    assert len(w2.posing.cset) == 1
    assert np.allclose(w2.posing.x, win.posing.x)
    w2.stop_processes()


def test_bad_files_are_refused_with_the_reason(tmp_path, win, dialogs):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not an image")
    dialogs.answer("open_files", [str(bad)])
    win.actions["open"].trigger()
    assert dialogs.messages() and "broken.png" in dialogs.messages()[-1]
    assert len(win.session.items) == 1  # nothing added, the open photo stays
    s = tmp_path / "s.json"
    s.write_text('{"format": "posetrace-session",\n "version": 7}')
    dialogs.answer("open_file", str(s))
    dialogs.answer("question", "discard", title="Unsaved")
    win.actions["open_session"].trigger()
    assert "s.json" in dialogs.messages()[-1]
    assert len(win.session.items) == 1  # the open session is kept


def test_tab_cycles_alternatives_from_the_keyboard(qtbot, win, ch, prior):
    px = _truth_pixels(win.posing, ch, prior, seed=11)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n])
    win.searches.start()
    win.searches.wait()
    qtbot.waitUntil(lambda: win.sessions.searches_done >= 1, timeout=20_000)
    if len(win.posing.hypotheses) < 2:
        pytest.skip("this pose has a single minimum")
    i = win.posing.hypothesis_index
    win.photo.setFocus()
    QTest.keyClick(win.photo, Qt.Key_Tab)
    assert win.posing.hypothesis_index == (i + 1) % len(win.posing.hypotheses)


def test_browsing_photos_does_not_dirty_the_session(tmp_path, win, photo, dialogs):
    other = tmp_path / "other.png"
    cv2.imwrite(str(other), np.full((480, 640, 3), 120, np.uint8))
    _open(win, dialogs, other)
    s = tmp_path / "s.json"
    win.session.save(s)
    assert not win.session.dirty
    _click_photo(win, 0)
    _click_photo(win, 1)
    win.sessions.autosave()
    assert not win.session.dirty
    win.posing.set_point2d("head", (320.0, 100.0))
    _click_photo(win, 0)
    assert win.session.dirty and win.session.items[1].constraints["constraints"]


def test_keypoints_import_and_export_all_from_the_menu(
    tmp_path, qtbot, win, ch, prior, photo, dialogs
):
    import json

    from core.mocap.bvh import read_bvh

    px = _truth_pixels(win.posing, ch, prior, seed=4)
    order = [
        "nose",
        "neck",
        "right_shoulder",
        "right_elbow",
        "right_wrist",
        "left_shoulder",
        "left_elbow",
        "left_wrist",
        "mid_hip",
        "right_hip",
        "right_knee",
        "right_ankle",
        "left_hip",
        "left_knee",
        "left_ankle",
    ]  # BODY_25, first 15
    flat = []
    for name in order + [None] * 10:
        if name in px and name != "neck":
            flat += [float(px[name][0]), float(px[name][1]), 0.9]
        else:
            flat += [0.0, 0.0, 0.0]
    kp = tmp_path / "photo_keypoints.json"
    kp.write_text(json.dumps({"version": 1.3, "people": [{"pose_keypoints_2d": flat}]}))
    win.posing.set_point2d("head", (480.0, 300.0))
    dialogs.answer("open_file", str(kp))
    win.actions["keypoints"].trigger()
    assert sum(1 for c in win.posing.cset if c.source == "keypoints") >= 12
    assert win.posing.undo_label() == "import keypoints"  # one undoable edit
    win.searches.wait(60_000)  # the imported photos are solved on the worker
    qtbot.waitUntil(lambda: not win.searches.batch_running(), timeout=60_000)
    got = win.posing.landmark_pixels()
    assert np.median([np.linalg.norm(got[n] - px[n]) for n in ("left_knee", "right_wrist")]) < 5
    win.searches.wait()
    dialogs.answer("open_folder", str(tmp_path / "bvh"))
    win.actions["export_all"].trigger()
    out = sorted((tmp_path / "bvh").iterdir())
    assert [p.name for p in out] == ["photo.bvh"]
    assert read_bvh(out[0]).frames.shape[0] == 1


def test_recovery_is_offered_for_a_newer_autosave(tmp_path, qtbot, win, ch, prior, dialogs):
    s = tmp_path / "s.json"
    win.session.save(s)
    win.posing.set_point2d("head", (480.0, 300.0))
    win.sessions.autosave()  # the app "crashes" here: the autosave holds the click
    assert Session.autosave_path(s).exists()
    dialogs.answer("question", "yes", title="Recover")
    w2 = MainWindow(ch, prior)
    qtbot.addWidget(w2)
    w2.sessions.open_session(str(s))
    assert [c.point for c in w2.posing.cset] == ["head"]
    assert w2.session.dirty  # recovered work is not yet saved


def test_posetrace_starts_the_window(photo, monkeypatch):
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from core.cli.main import main

    seen = []

    def quit_soon():
        for w in QApplication.topLevelWidgets():
            if isinstance(w, MainWindow):
                seen.append((w.isVisible(), len(w.session.items)))
                w.session.path = None
        QApplication.instance().exit(0)

    # a timer needs an application: alone (pytest -k) this test is the first to make one
    QApplication.instance() or QApplication([])
    QTimer.singleShot(1500, quit_soon)
    assert main(["open", str(photo)]) == 0
    assert seen and seen[0] == (True, 1)


def test_solve_all_photos_in_the_background(tmp_path, qtbot, win, ch, prior, dialogs):
    other = tmp_path / "other.png"
    cv2.imwrite(str(other), np.full((1280, 960, 3), 150, np.uint8))
    _open(win, dialogs, other)  # now on photo 1
    px = _truth_pixels(win.posing, ch, prior, seed=8)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n])
    _click_photo(win, 0)  # photo 0: clicks too, and left open
    for n in PHOTO_JOINTS[:8]:
        win.posing.set_point2d(n, px[n] + 2)
    win.actions["solve_all"].trigger()
    assert "solving 2 photo(s)" in win.statusBar().currentMessage()
    win.searches.wait(60_000)
    qtbot.waitUntil(lambda: not win.searches.batch_running(), timeout=60_000)
    assert [it.status for it in win.session.items] == ["posed", "posed"]
    got = win.posing.landmark_pixels(np.asarray(win.session.items[1].pose))
    assert max(np.linalg.norm(got[n] - px[n]) for n in PHOTO_JOINTS) < 5


def test_the_sample_photo_opens(qtbot, ch, prior):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.actions["sample"].trigger()
    assert len(w.session.items) == 1
    assert (w.posing.camera.width, w.posing.camera.height) == (960, 1280)


def test_opening_a_session_asks_before_discarding_work(tmp_path, qtbot, win, ch, dialogs):
    other = Session.new(ch)
    p = tmp_path / "other.json"
    other.save(p)
    win.posing.set_point2d("head", (480.0, 300.0))
    dialogs.answer("open_file", str(p))
    dialogs.answer("question", "cancel", title="Unsaved")
    win.actions["open_session"].trigger()
    assert [a.kind for a in dialogs.asked[-2:]] == ["open_file", "question"]
    assert len(win.session.items) == 1  # cancelled: the work stays
    assert [c.point for c in win.posing.cset] == ["head"]


def test_the_search_process_answers_drops_and_restarts(qtbot, ch, prior):
    from app.workers.search_worker import SearchError, SearchWorker
    from core.annotate.posing import Posing

    p = Posing.for_image(ch, prior, 960, 1280)
    x = sample_poses(prior, ch, 1, random_state=9).X[0].copy()
    x[[0, 2]] = p.standing_pose()[[0, 2]]
    px = p.landmark_pixels(x)
    for n in PHOTO_JOINTS:
        p.set_point2d(n, px[n])
    got = []
    w = SearchWorker(ch, prior)
    w.done.connect(lambda tag, req, out: got.append((tag, out)))
    try:
        req = p.search_request(starts=2)
        for tag in ("a", "b", "c"):
            w.submit(tag, req)
        assert w.cancel(lambda t: t == "b") == 1  # queued: dropped before it costs
        w.submit("urgent", req, first=True)  # the user's edit goes ahead of a batch
        assert w.wait(60)
        assert [t for t, _ in got] == ["a", "urgent", "c"]
        assert all(out.hypotheses for _, out in got)
        assert p.offer(req, got[0][1])
        w._proc.kill()  # the process dies: the next request restarts it
        w._proc.wait()
        qtbot.wait(200)
        w.submit("d", req)
        assert w.wait(60) and got[-1][0] == "d"
        assert not isinstance(got[-1][1], SearchError)
    finally:
        w.shutdown()


def test_solve_all_reaches_a_photo_opened_earlier(tmp_path, qtbot, win, ch, prior, dialogs):
    other = tmp_path / "other.png"
    cv2.imwrite(str(other), np.full((1280, 960, 3), 150, np.uint8))
    _open(win, dialogs, other)  # photo 1 open
    px = _truth_pixels(win.posing, ch, prior, seed=8)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n])
    win.worker.cancel()
    win.searches.wait(60_000)
    win.posing.reset_pose()  # the cached Posing holds the standing pose
    standing = win.posing.x.copy()
    _click_photo(win, 0)  # photo 1 is left with a cached Posing
    win.actions["solve_all"].trigger()
    win.searches.wait(60_000)
    qtbot.waitUntil(lambda: not win.searches.batch_running(), timeout=60_000)
    stored = np.asarray(win.session.items[1].pose)
    assert not np.allclose(stored, standing)
    _click_photo(win, 1)
    assert np.allclose(win.posing.x, stored)  # the Solve-all pose, not the cached one
    win.searches.wait(60_000)  # opening a solved photo searches its alternatives
    assert win.posing.hypotheses


def test_a_new_session_takes_no_results_from_the_old_ones_solve_all(
    tmp_path, qtbot, win, ch, prior, dialogs
):
    px = _truth_pixels(win.posing, ch, prior, seed=8)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n])
    s = tmp_path / "s.json"
    win.session.path = s
    assert win.sessions.save_session()
    other = tmp_path / "other.png"
    cv2.imwrite(str(other), np.full((1280, 960, 3), 150, np.uint8))
    _open(win, dialogs, other)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n] + 1)
    assert win.sessions.save_session()
    _click_photo(win, 0)
    win.actions["solve_all"].trigger()
    dialogs.answer("open_file", str(s))
    win.actions["open_session"].trigger()  # the same file, reopened while the batch runs
    assert not win.session.dirty
    win.searches.wait(60_000)
    assert not win.session.dirty  # the old batch's results did not land here


def test_closing_the_window_frees_gl_and_stops_reader_threads(qtbot, win, ch, prior, dialogs):
    """Quit frees every GL context (3D view, thumbnails, camera view) and joins the
    threads that read the search, drag and detection processes: a thread left emitting into
    the window while Qt deletes it, or a context freed by a finalizer at interpreter
    exit, ended ``posetrace`` with a segfault (exit -11) after Quit, once in CI."""
    import threading

    px = _truth_pixels(win.posing, ch, prior, seed=11)
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(n, px[n])
    win.posing_tools.set_camera_view(True)
    win.searches.start()
    assert win.searches.wait()
    qtbot.waitUntil(lambda: win.posing_tools.strip._renderer is not None, timeout=20_000)
    qtbot.waitUntil(lambda: win.posing_tools.camera_view._renderer is not None, timeout=20_000)
    assert win.view3d._renderer is not None
    win.drag_solver.start()
    qtbot.waitUntil(lambda: win.drag_solver.ready, timeout=60_000)
    readers = list(win.worker._readers) + list(win.drag_solver.process._readers)
    assert len(readers) >= 2 and all(t.is_alive() for t in readers)
    dialogs.answer("question", "discard")
    assert win.close()
    assert win.view3d._renderer is None
    assert win.posing_tools.strip._renderer is None
    assert win.posing_tools.camera_view._renderer is None
    assert not any(t.is_alive() for t in readers)
    assert not [t for t in threading.enumerate() if t in readers]


def test_the_solvers_warnings_reach_the_status_bar(qtbot, win, monkeypatch):
    """A solve that had to fall back (SolveResult.warnings: a numerical failure turned
    into the best finite pose) says so in the status bar after the user's drag."""
    from core.solve.solver import Solver

    original = Solver.solve

    def warned(self, *a, **k):
        res = original(self, *a, **k)
        res.warnings = ["camera 'photo': PnP could not place the body (test)"]
        return res

    monkeypatch.setattr(Solver, "solve", warned)
    a = _screen(win, win.posing.landmark_pixels()["left_wrist"])
    _drag(win, a, a + QPoint(30, -20))
    msg = win.statusBar().currentMessage()
    assert "Note from the solver" in msg and "PnP could not place the body" in msg
