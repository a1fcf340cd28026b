"""``posetrace open`` (the application with files; ``posetrace`` alone starts it
empty) and ``posetrace bench drag`` (what one mouse move costs while dragging)."""

from __future__ import annotations

import argparse
import contextlib
import json
import time


def register(commands, bench) -> None:
    p = commands.add_parser(
        "open",
        help="start the application with photos or a session",
        description="Start the posetrace window. Images become a new session's photos; a "
        ".json file is opened as a session.",
    )
    p.add_argument("files", nargs="*", help="photos (png, jpg, ...) or a session .json")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.set_defaults(func=cmd_open)

    p = bench.add_parser(
        "drag",
        help="one mouse move while dragging a joint: warm solve, 3D view render",
        description="Drags a wrist across the photo with 1, 6 and 14 other clicks held and "
        "times each mouse move: the warm solve (core.posing, what the window does), a cold "
        "solve per move as the baseline, and the 3D view's render at 640x480 with and "
        "without multisampling (skipped without OpenGL). Prints medians and p95 as JSON.",
    )
    p.add_argument("--moves", type=int, default=60, help="mouse moves per case")
    p.add_argument("--json", action="store_true", help="(always JSON; accepted for symmetry)")
    p.add_argument(
        "--window",
        action="store_true",
        help="also drag in the real window (offscreen Qt), the view through the photo camera "
        "on: GUI-thread ms per mouse move (median, p95, max), idle and while a background "
        "search runs, and the camera view's render ms per frame (overlay_frame_ms)",
    )
    p.set_defaults(func=cmd_bench_drag)


def cmd_open(args: argparse.Namespace) -> int:
    from core.cli import start_app

    return start_app(args)


def _stats(ms: list[float], worst: bool = False) -> dict:
    import numpy as np

    a = np.asarray(ms)
    out = {
        "median_ms": round(float(np.median(a)), 3),
        "p95_ms": round(float(np.percentile(a, 95)), 3),
    }
    if worst:
        out["max_ms"] = round(float(a.max()), 3)
    return out


def bench_drag(moves: int = 60) -> dict:
    import numpy as np

    from core.posing import Posing
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.sample import sample_poses
    from core.skeleton import PHOTO_JOINTS, default_character

    ch = default_character()
    prior = load_prior(resource_path(DEFAULT_PRIOR))
    out: dict = {}
    probe = Posing.for_image(ch, prior, 960, 1280)
    probe.set_point2d("head", probe.landmark_pixels()["head"])  # numba compiled before timing
    held = {"1": PHOTO_JOINTS[:1], "6": PHOTO_JOINTS[:6], "14": PHOTO_JOINTS}
    for case, names in held.items():
        posing = Posing.for_image(ch, prior, 960, 1280)
        x = sample_poses(prior, ch, 1, random_state=2).X[0].copy()
        x[[0, 2]] = posing.standing_pose()[[0, 2]]
        px = posing.landmark_pixels(x)
        for n in names:
            if n != "left_wrist":
                posing.set_point2d(n, px[n])
        posing.solve()  # as in the window, where each click was solved before the drag
        x_clicked = posing.x.copy()
        start = posing.landmark_pixels()["left_wrist"]
        path = start + np.outer(np.linspace(0, 1, moves), [-120.0, -200.0])
        warm, its, lag = _drag_along(posing, path)
        cold = []
        for p in path[:: max(1, moves // 20)]:  # the baseline: a cold solve per move
            posing.cset.update(posing.constraint_on("left_wrist"), target=tuple(p))
            t = time.perf_counter()
            posing.solver.solve(posing.cset)
            cold.append(1e3 * (time.perf_counter() - t))
        w, c = _stats(warm), _stats(cold)
        out[case] = {
            "clicks": len(posing.cset),
            "warm_solve": w,
            "cold_solve_baseline": c,
            "cold_over_warm_median": round(c["median_ms"] / max(w["median_ms"], 1e-9), 1),
            "iterations_per_move_mean": round(float(np.mean(its)), 2),
            "warm_ms_per_iteration": round(float(np.sum(warm) / max(np.sum(its), 1)), 3),
            # how near the mouse the dragged point is after each move (px): what the
            # iteration cap per move (core.posing.DRAG_ITERATIONS) must not lose
            "tracking_px": _tracking(lag),
        }
        if case == "14":  # the same drag without the cap per move, as the baseline
            posing.x = x_clicked.copy()
            posing.cset.update(posing.constraint_on("left_wrist"), target=tuple(start))
            with _drag_iterations(posing, posing.solver.options.max_iterations):
                w20, its20, lag20 = _drag_along(posing, path)
            out[case]["uncapped_baseline"] = {
                "warm_solve": _stats(w20),
                "iterations_per_move_mean": round(float(np.mean(its20)), 2),
                "tracking_px": _tracking(lag20),
            }
    out["14_consensus"] = _bench_anchored(ch, prior, moves)
    out["figure"] = _bench_figure(ch, prior, moves)
    std14 = out["14"]
    out["figure"]["warm_over_standard_14_median"] = round(
        out["figure"]["warm_solve"]["median_ms"] / max(std14["warm_solve"]["median_ms"], 1e-9), 2
    )
    out["figure"]["ms_per_iteration_over_standard_14"] = round(
        out["figure"]["warm_ms_per_iteration"] / max(std14["warm_ms_per_iteration"], 1e-9), 2
    )
    out["render"] = _bench_render(ch, probe.x, moves)
    return out


def _bench_anchored(ch, prior, moves: int) -> dict:
    """The 14-click drag from the search's consensus answer, as the window puts it on
    screen: each move keeps the consensus's anchor outside the dragged arm
    (``Posing._anchored``); the baseline is the same drag without it, in the same
    process. ``"settle_cm"``: how far the first move (the mouse not yet moved) takes the
    figure from the consensus (mean over the joints)."""
    import numpy as np

    from core.posing import Posing, _mpjpe, search
    from core.sample import sample_poses
    from core.skeleton import PHOTO_JOINTS

    posing = Posing.for_image(ch, prior, 960, 1280)
    x = sample_poses(prior, ch, 1, random_state=2).X[0].copy()
    x[[0, 2]] = posing.standing_pose()[[0, 2]]
    px = posing.landmark_pixels(x)
    for n in PHOTO_JOINTS:
        posing.set_point2d(n, px[n])
    req = posing.search_request()
    posing.offer(req, search(ch, prior, req))
    anchor, consensus = posing._anchor, posing.x.copy()
    start = posing.landmark_pixels()["left_wrist"]
    path = start + np.outer(np.linspace(0, 1, moves), [-120.0, -200.0])
    out: dict = {"anchored": anchor is not None}
    for key, a in (("warm_anchored", anchor), ("baseline_without_anchor", None)):
        posing.x, posing._anchor = consensus.copy(), a
        posing.cset.update(posing.constraint_on("left_wrist"), target=tuple(start))
        warm, its, lag = _drag_along(posing, path[:1])
        settle = _mpjpe(posing.character, posing.x, consensus)
        posing.x, posing._anchor = consensus.copy(), a
        warm, its, lag = _drag_along(posing, path)
        out[key] = {
            "warm_solve": _stats(warm),
            "iterations_per_move_mean": round(float(np.mean(its)), 2),
            "tracking_px": _tracking(lag),
            "settle_cm": round(100 * settle, 2),
        }
    out["anchored_over_baseline_median"] = round(
        out["warm_anchored"]["warm_solve"]["median_ms"]
        / max(out["baseline_without_anchor"]["warm_solve"]["median_ms"], 1e-9),
        2,
    )
    return out


def _drag_along(posing, path) -> tuple[list[float], list[int], list[float]]:
    """Drag the left wrist along ``path``: ms and iterations per move, and how far
    the wrist is from the mouse after each (px)."""
    import numpy as np

    warm, its, lag = [], [], []
    posing.begin_drag("left_wrist")
    for p in path:
        t = time.perf_counter()
        its.append(posing.drag_to(p).iterations)
        warm.append(1e3 * (time.perf_counter() - t))
        lag.append(float(np.linalg.norm(posing.landmark_pixels()["left_wrist"] - p)))
    posing.end_drag()
    return warm, its, lag


def _tracking(lag: list[float]) -> dict:
    import numpy as np

    return {
        "median": round(float(np.median(lag)), 2),
        "p95": round(float(np.percentile(lag, 95)), 2),
    }


@contextlib.contextmanager
def _drag_iterations(posing, n: int):
    """The drag's iteration cap per move set to ``n`` for a baseline."""
    old, posing.drag_iterations = posing.drag_iterations, n
    try:
        yield
    finally:
        posing.drag_iterations = old


def _bench_figure(ch, prior, moves: int) -> dict:
    """A chibi figurine with Fit proportions, 13 clicks held and the left wrist dragged
    along the same path: each move is the warm pose-only solve on the fitted figure
    (the scales stay fixed while dragging), the release refits them."""
    import numpy as np

    from core import kinematics as K
    from core.posing import Posing
    from core.proportions import Proportions, sample_proportions, scaled_character
    from core.sample import sample_poses
    from core.skeleton import PHOTO_JOINTS

    posing = Posing.for_image(ch, prior, 960, 1280)
    posing.set_preset("chibi")
    truth = sample_proportions(Proportions.from_preset("chibi"), np.random.default_rng(3))
    fig = scaled_character(ch, truth)
    x = sample_poses(prior, ch, 1, random_state=2).X[0].copy()
    x[[0, 2]] = posing.standing_pose()[[0, 2]]
    x[1] = fig.rest_height()
    y = posing.camera.project(K.point_positions(fig, x, K.compile_points(fig, list(PHOTO_JOINTS))))
    for n, t in zip(PHOTO_JOINTS, y, strict=True):
        if n != "left_wrist":
            posing.set_point2d(n, t)
    posing.solve()  # the clicks solved (and the figure fitted) before the drag, as in the window
    fitted = posing.proportions.key()
    start = posing.landmark_pixels()["left_wrist"]
    path = start + np.outer(np.linspace(0, 1, moves), [-120.0, -200.0])
    warm, its = [], []
    posing.begin_drag("left_wrist")
    for p in path:
        t = time.perf_counter()
        its.append(posing.drag_to(p).iterations)
        warm.append(1e3 * (time.perf_counter() - t))
    held = posing.proportions.key() == fitted
    t = time.perf_counter()
    posing.end_drag()
    release = 1e3 * (time.perf_counter() - t)
    return {
        "clicks": len(posing.cset),
        "preset": "chibi",
        "warm_solve": _stats(warm),
        "iterations_per_move_mean": round(float(np.mean(its)), 2),
        "warm_ms_per_iteration": round(float(np.sum(warm) / max(np.sum(its), 1)), 3),
        "proportions_fixed_while_dragging": held,
        "refit_on_release_ms": round(release, 2),
        "refitted_on_release": posing.proportions.key() != fitted,
    }


def _bench_render(ch, x, moves: int) -> dict:
    try:
        from app.render3d import SkeletonRenderer
        from core.camera import OrbitCamera
    except ImportError as exc:
        return {"skipped": f"no renderer ({exc})"}
    r = SkeletonRenderer(ch, 640, 480)
    orbit = OrbitCamera(azimuth=30.0, elevation=12.0, distance=4.2, target=(0, 0.9, 0))
    res = {}
    try:
        for aa in (False, True):
            r.antialias = aa
            r.render(x, orbit)  # context and scene made before timing
            ms = []
            for k in range(moves):
                t = time.perf_counter()
                r.render(x, orbit.orbit(k * 0.5, 0.0))
                ms.append(1e3 * (time.perf_counter() - t))
            res["multisampled" if aa else "dragging"] = _stats(ms)
    except RuntimeError as exc:
        return {"skipped": str(exc)}
    finally:
        r.close()
    return res


def cmd_bench_drag(args: argparse.Namespace) -> int:
    if args.moves < 2:
        from core.errors import PosetraceError

        raise PosetraceError(f"--moves must be >= 2, got {args.moves}")
    out = bench_drag(args.moves)
    if args.window:
        out["window"] = bench_window(args.moves)
    print(json.dumps(out))
    return 0


def sample_window_clicked():
    """(QApplication, MainWindow) on the sample photo with its 14 joints clicked where
    its sidecar's true pose projects them, the search done: the benches' window."""
    import os

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from core import kinematics as K
    from core.camera import PinholeCamera
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.skeleton import PHOTO_JOINTS, default_character

    app = QApplication.instance() or QApplication([])
    ch = default_character()
    win = MainWindow(ch, load_prior(resource_path(DEFAULT_PRIOR)))
    win.resize(1500, 900)
    win.show()
    photo = resource_path("photos/mannequin_kick.jpg")
    side = json.loads(photo.with_suffix(".json").read_text())
    win.open_photos([str(photo)])
    truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    for n in PHOTO_JOINTS:
        win.posing.set_point2d(
            n, cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
        )
    win.wait_for_search(60_000)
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
            win.start_search()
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
        out[case] = _stats(ms, worst=True)
        win.wait_for_search(60_000)
    out["camera_view_cost_median"] = round(
        out["idle"]["median_ms"] / max(out["camera_view_off"]["median_ms"], 1e-9), 2
    )
    out["drag_process_gain_median"] = round(
        out["idle_solved_on_gui_thread"]["median_ms"] / max(out["idle"]["median_ms"], 1e-9), 2
    )
    if drags.answer_ms:
        out["drag_answer_ms"] = _stats(drags.answer_ms)
    if overlay.failed or not frames:
        out["overlay_frame_ms"] = {"skipped": overlay.failed or "no camera-view frame"}
    else:
        out["overlay_frame_ms"] = _stats(frames)
        out["overlay_frames"] = len(frames)
        out["photo_size"] = [win.posing.camera.width, win.posing.camera.height]
    win.session.path = None
    win.stop_processes()
    return out
