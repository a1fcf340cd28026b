"""The window's benchmarks, offscreen: GUI-thread time per mouse move in the real window
on the sample photo (``posetrace bench drag --window``, ``bench panel``), and the window
opening a large session (``bench window-open``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from core.evaluation.timing import timing_stats


def sample_window_clicked():
    """(QApplication, MainWindow) on the sample photo with its 14 joints clicked where
    its sidecar's true pose projects them, the search done: the benches' window."""
    import os

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np
    from PySide6.QtWidgets import QApplication

    from app.window.main_window import MainWindow
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.geometry.camera import PinholeCamera
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    app = QApplication.instance() or QApplication([])
    ch = default_character()
    win = MainWindow(ch, load_prior(resource_path(DEFAULT_PRIOR)))
    win.resize(1500, 900)
    win.show()
    photo = resource_path("photos/mannequin_kick.jpg")
    side = json.loads(photo.with_suffix(".json").read_text())
    win.sessions.open_photos([str(photo)])
    truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(
            n, cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
        )
    win.searches.wait(60_000)
    return app, win


def bench_window(moves: int = 60) -> dict:
    """GUI-thread time per mouse move of a drag in the window (14 clicks held, the view
    through the photo camera on), from the mouse event to the repainted photo view,
    idle and with a search running, the moves solved in the window's drag process (as
    the window does once that process is ready); the same drag with the camera view
    off first, and with the moves solved on the GUI thread last (the window before the
    drag process, and while it starts), as baselines in this process
    (``camera_view_cost_median``: on / off; ``drag_process_gain_median``: GUI-thread
    solves / drag process); how far the dragged wrist is from the mouse after each move
    (``tracking_px``: the process answers one solve behind) and how many moves got a new
    pose; and the camera view's own render time per frame (``overlay_frame_ms``)."""
    import os

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np
    from PySide6.QtCore import QPoint, QPointF, Qt
    from PySide6.QtTest import QTest

    app, win = sample_window_clicked()
    drags = win.drag_solver
    drags.start()
    end = time.monotonic() + 60
    while not drags.ready and time.monotonic() < end:
        app.processEvents()
        time.sleep(0.005)
    overlay = win.posing_tools.camera_view
    vp = win.photo.viewport()
    out: dict = {"clicks": len(win.posing.cset), "drag_process_ready": drags.ready}
    frames: list[float] = []
    cases = ("camera_view_off", "idle", "search_running", "idle_solved_on_gui_thread")
    for case in cases:
        if case == "idle":
            win.posing_tools.actions["camera_view"].trigger()  # as the user's V does
            app.processEvents()
            out["camera_view"] = overlay.item.isVisible()
        drags.enabled = case != "idle_solved_on_gui_thread"
        start = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()["left_wrist"]))
        if case == "search_running":
            win.searches.start()
        QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
        ms, off = [], []
        n0, taken0 = len(overlay.frame_ms), drags.taken
        paints0 = win.photo.overlay_paints
        for k in range(moves):
            mouse = start + QPoint(3 * (k % 20), -2 * (k % 20))
            t = time.perf_counter()
            QTest.mouseMove(vp, mouse)
            app.processEvents()  # what the event loop does next: the repaint, the timers
            ms.append(1e3 * (time.perf_counter() - t))
            at = win.photo.mapToScene(mouse)
            wrist = win.posing.landmark_pixels()["left_wrist"]
            off.append(float(np.hypot(wrist[0] - at.x(), wrist[1] - at.y())))
        # every move was drawn on the photo (once each: a repaint() here as well as the
        # update the move posts drew it twice)
        out.setdefault("photo_paints_per_move", {})[case] = round(
            (win.photo.overlay_paints - paints0) / moves, 2
        )
        out.setdefault("tracking_px", {})[case] = round(float(np.median(off)), 2)
        if drags.enabled:
            out.setdefault("new_pose_per_move", {})[case] = round((drags.taken - taken0) / moves, 2)
        if case != "camera_view_off":
            frames += overlay.frame_ms[n0:]
            pm = overlay.item.pixmap()
            out["overlay_size_dragging"] = [pm.width(), pm.height()]
        QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, start)
        out[case] = timing_stats(ms, worst=True)
        win.searches.wait(60_000)
    out["camera_view_cost_median"] = round(
        out["idle"]["median_ms"] / max(out["camera_view_off"]["median_ms"], 1e-9), 2
    )
    out["drag_process_gain_median"] = round(
        out["idle_solved_on_gui_thread"]["median_ms"] / max(out["idle"]["median_ms"], 1e-9), 2
    )
    if drags.answer_ms:
        out["drag_answer_ms"] = timing_stats(drags.answer_ms)
    if overlay.failed or not frames:
        out["overlay_frame_ms"] = {"skipped": overlay.failed or "no camera-view frame"}
    else:
        out["overlay_frame_ms"] = timing_stats(frames)
        out["overlay_frames"] = len(frames)
        out["photo_size"] = [win.posing.camera.width, win.posing.camera.height]
    win.session.path = None
    win.stop_processes()
    return out


def bench_panel(moves: int = 100) -> dict:
    import os

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np

    app, win = sample_window_clicked()
    app.processEvents()
    p = win.posing
    start = p.landmark_pixels()["left_wrist"]
    path = start + np.outer(np.sin(np.linspace(0, 3 * np.pi, moves)), [60.0, -90.0])
    update, repaint = [], []
    p.begin_drag("left_wrist")
    for q in path:
        # the drag's own solve (posing.drag_to) is the solver's cost, not the panel's:
        # it runs with the window's listeners held, then the update is timed alone
        with p.changed.blocked():
            p.drag_to(q)
        t = time.perf_counter()
        win.pose_feedback.update()
        update.append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        win.solver_panel.repaint()
        win.constraints.viewport().repaint()
        repaint.append(1e3 * (time.perf_counter() - t))
    p.end_drag()
    out = {
        "constraints": len(p.cset),
        "update": timing_stats(update),
        "repaint": timing_stats(repaint),
        "moves": moves,
    }
    win.session.path = None
    win.session.mark_saved()  # nothing to ask at exit
    win.stop_processes()
    return out


#: Hard links made of one copy of the photo (ext4 allows 65,000 a file).
LINKS_PER_FILE = 50_000


def make_window_session(folder, n: int, missing_every: int = 1000):
    """A store of ``n`` photos in ``folder`` for the window to open: each the shipped
    mannequin photo (a hard link of it under its own name, ``photos/pNNNNNNN.jpg``) with
    its 28 clicks and pose (:func:`core.evaluation.bench_session.template_item`); every
    ``missing_every``-th photo (from the second) has no file, as moved photos have not."""
    import os
    import shutil
    from pathlib import Path

    from core.body.skeleton import default_character
    from core.evaluation.bench_session import template_item, write_store
    from core.resources import resource_path

    folder = Path(folder)
    photos = folder / "photos"
    photos.mkdir(parents=True, exist_ok=True)
    sample = resource_path("photos/mannequin_kick.jpg")
    for i in range(n):
        if i % LINKS_PER_FILE == 0:  # a file system's links per file are limited (ext4: 65,000)
            src = photos / f"source{i // LINKS_PER_FILE}.jpg"
            shutil.copy(sample, src)
        if missing_every and i % missing_every == 1:
            continue
        os.link(src, photos / f"p{i:07d}.jpg")
    path = folder / f"s{n}.ptsession"
    write_store(path, template_item(default_character()), n)
    return path


def open_window(session, code: str | None = None, screenshot: str | None = None) -> dict:
    """One fresh process of the posetrace in source tree ``code`` (default: this one)
    opening ``session`` in the window (:mod:`app.window.open_child`): its JSON."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    source = (Path(__file__).with_name("open_child.py")).read_text()
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", PYOPENGL_PLATFORM="egl")
    if code:
        env["PYTHONPATH"] = str(code)
    cmd = [sys.executable, "-c", source, str(session)] + ([str(screenshot)] if screenshot else [])
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, cwd=code)
    if out.returncode != 0:
        raise RuntimeError(f"window-open child failed: {out.stderr.strip()[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _medians(runs: list[dict], keys: tuple[str, ...]) -> dict:
    import numpy as np

    out = {k: round(float(np.median([r[k] for r in runs])), 4) for k in keys}
    return out | {k: int(v) for k, v in out.items() if k.endswith("_bytes")}


def _open_both(path, repeats, baseline, screenshot, log) -> dict:
    """``path`` opened ``repeats`` times by this tree and by ``baseline`` (interleaved:
    the machine's load falls on both alike): medians, runs, the ratios."""
    keys = ("build_s", "first_paint_s", "autosave_s", "autosave_bytes", "rss_mb")
    runs: dict[str, list[dict]] = {"this": [], "baseline": []}
    for k in range(repeats):
        for which in ("baseline", "this") if baseline else ("this",):
            shot = screenshot if which == "this" and k == repeats - 1 else None
            res = open_window(path, baseline if which == "baseline" else None, shot)
            runs[which].append(res)
            if log is not None:
                log(f"{Path(path).name} {which} {k + 1}/{repeats}: {res}")
    out = {"photos": runs["this"][0]["photos"]} | _medians(runs["this"], keys)
    out["runs"] = runs["this"]
    if baseline:
        base = _medians(runs["baseline"], keys)
        out["baseline"] = base | {"runs": runs["baseline"]}
        out["first_paint_ratio"] = round(base["first_paint_s"] / max(out["first_paint_s"], 1e-9), 1)
        out["autosave_ratio"] = round(base["autosave_s"] / max(out["autosave_s"], 1e-9), 1)
    return out


def bench_window_open(
    photos: int = 100_000,
    repeats: int = 3,
    baseline: str | None = None,
    screenshot: str | None = None,
    json_photos: int = 0,
    log=None,
) -> dict:
    """``posetrace bench window-open``: the window opening a generated store of
    ``photos`` photos (:func:`make_window_session`) as ``posetrace open`` does, each run
    a fresh process (:mod:`app.window.open_child`): medians of ``repeats`` runs of the
    time to build the window and to its first paint (the Photos list and the photo
    drawn), of its autosave after one edit of the open photo (seconds on the GUI thread,
    and the file's bytes), and the peak memory. ``json_photos``: also the same photos'
    first ``json_photos`` as a JSON session (``json``). ``baseline``: an older source tree
    measured in the same run, runs interleaved (``baseline``, ``first_paint_ratio`` and
    ``autosave_ratio``: baseline / this)."""
    import os
    import tempfile

    from core.body.skeleton import default_character
    from core.evaluation.bench_session import template_item, write_json

    with tempfile.TemporaryDirectory(prefix="bench-window-open-") as tmp:
        t = time.perf_counter()
        path = make_window_session(tmp, photos)
        made = time.perf_counter() - t
        out = _open_both(path, repeats, baseline, screenshot, log)
        out["window_first_paint_s"] = out["first_paint_s"]
        if json_photos:
            js = Path(tmp) / f"s{json_photos}.json"
            write_json(js, template_item(default_character()), min(json_photos, photos))
            out["json"] = _open_both(js, repeats, baseline, None, log)
    out["conditions"] = {
        "cores": os.cpu_count(),
        "load_avg": [round(v, 2) for v in os.getloadavg()],
        "session_build_s": round(made, 1),
        "repeats": repeats,
        "date": time.strftime("%Y-%m-%d"),
    }
    return out
