"""``posetrace bench drag``: what one mouse move costs while dragging a joint, through
:class:`core.annotate.posing.Posing` as the window drags (the window's own GUI-thread
time is :mod:`app.window.bench`; the 3D view's render time :mod:`app.render.bench`)."""

from __future__ import annotations

import contextlib
import time

import numpy as np

from core.evaluation.timing import timing_stats, tracking_stats


def bench_drag(moves: int = 60) -> dict:

    from core.annotate.posing import Posing
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.prior import load_prior
    from core.prior.sample import sample_poses
    from core.resources import DEFAULT_PRIOR, resource_path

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
        w, c = timing_stats(warm), timing_stats(cold)
        out[case] = {
            "clicks": len(posing.cset),
            "warm_solve": w,
            "cold_solve_baseline": c,
            "cold_over_warm_median": round(c["median_ms"] / max(w["median_ms"], 1e-9), 1),
            "iterations_per_move_mean": round(float(np.mean(its)), 2),
            "warm_ms_per_iteration": round(float(np.sum(warm) / max(np.sum(its), 1)), 3),
            # how near the mouse the dragged point is after each move (px): what the
            # iteration cap per move (core.annotate.posing.DRAG_ITERATIONS) must not lose
            "tracking_px": tracking_stats(lag),
        }
        if case == "14":  # the same drag without the cap per move, as the baseline
            posing.x = x_clicked.copy()
            posing.cset.update(posing.constraint_on("left_wrist"), target=tuple(start))
            with _drag_iterations(posing, posing.solver.options.max_iterations):
                w20, its20, lag20 = _drag_along(posing, path)
            out[case]["uncapped_baseline"] = {
                "warm_solve": timing_stats(w20),
                "iterations_per_move_mean": round(float(np.mean(its20)), 2),
                "tracking_px": tracking_stats(lag20),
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
    out["render_pose"] = probe.x.copy()  # for the renderer's bench (app.render.bench)
    return out


def _bench_anchored(ch, prior, moves: int) -> dict:
    """The 14-click drag from the search's consensus answer, as the window puts it on
    screen: each move keeps the consensus's anchor outside the dragged arm
    (:meth:`core.annotate.anchor.Anchor.applied`); the baseline is the same drag without it, in the same
    process. ``"settle_cm"``: how far the first move (the mouse not yet moved) takes the
    figure from the consensus (mean over the joints)."""

    from core.annotate.background import search
    from core.annotate.posing import Posing, pose_distance
    from core.body.skeleton import PHOTO_JOINTS
    from core.prior.sample import sample_poses

    posing = Posing.for_image(ch, prior, 960, 1280)
    x = sample_poses(prior, ch, 1, random_state=2).X[0].copy()
    x[[0, 2]] = posing.standing_pose()[[0, 2]]
    px = posing.landmark_pixels(x)
    for n in PHOTO_JOINTS:
        posing.set_point2d(n, px[n])
    req = posing.search_request()
    posing.offer(req, search(ch, prior, req))
    anchor, consensus = posing.anchor, posing.x.copy()
    start = posing.landmark_pixels()["left_wrist"]
    path = start + np.outer(np.linspace(0, 1, moves), [-120.0, -200.0])
    out: dict = {"anchored": anchor is not None}
    for key, a in (("warm_anchored", anchor), ("baseline_without_anchor", None)):
        posing.x, posing.anchor = consensus.copy(), a
        posing.cset.update(posing.constraint_on("left_wrist"), target=tuple(start))
        warm, its, lag = _drag_along(posing, path[:1])
        settle = pose_distance(posing.character, posing.x, consensus)
        posing.x, posing.anchor = consensus.copy(), a
        warm, its, lag = _drag_along(posing, path)
        out[key] = {
            "warm_solve": timing_stats(warm),
            "iterations_per_move_mean": round(float(np.mean(its)), 2),
            "tracking_px": tracking_stats(lag),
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

    warm, its, lag = [], [], []
    posing.begin_drag("left_wrist")
    for p in path:
        t = time.perf_counter()
        its.append(posing.drag_to(p).iterations)
        warm.append(1e3 * (time.perf_counter() - t))
        lag.append(float(np.linalg.norm(posing.landmark_pixels()["left_wrist"] - p)))
    posing.end_drag()
    return warm, its, lag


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

    from core.annotate.posing import Posing
    from core.body import kinematics as K
    from core.body.proportions import Proportions, sample_proportions, scaled_character
    from core.body.skeleton import PHOTO_JOINTS
    from core.prior.sample import sample_poses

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
        "warm_solve": timing_stats(warm),
        "iterations_per_move_mean": round(float(np.mean(its)), 2),
        "warm_ms_per_iteration": round(float(np.sum(warm) / max(np.sum(its), 1)), 3),
        "proportions_fixed_while_dragging": held,
        "refit_on_release_ms": round(release, 2),
        "refitted_on_release": posing.proportions.key() != fitted,
    }
