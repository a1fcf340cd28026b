"""``posetrace bench detect``: detect + solve time per photo, as ``posetrace detect`` +
``posetrace solve`` ship (:func:`core.photo.repair.pose_photo`), against the previous
release's path run in the same process on the same photos, alternately (BlazePose on
the whole photo's regions only, the largest person, its unsure points off, one solve).

Each photo is read once; its detection and solve are timed separately. Medians and the
95th percentile over the photos; ``ratio``: shipped / baseline of the medians.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from core.annotate.posing import default_camera
from core.photo import detect as D
from core.photo.repair import detected_set, pose_photo
from core.solve.solver import SolveOptions, Solver

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def photos_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)


def _baseline(det: D.BlazePose, solver: Solver, rgb: np.ndarray) -> tuple[float, float]:
    t0 = time.perf_counter()
    people = det.detect(rgb)
    t1 = time.perf_counter()
    if people:
        cam = default_camera(solver.ch, rgb.shape[1], rgb.shape[0])
        cset = detected_set(solver.ch, D.choose(people, "largest"), cam, unsure="off")
        solver.solve(cset, hypotheses=3)
    return t1 - t0, time.perf_counter() - t1


def _shipped(det: D.BlazePose, solver: Solver, rgb: np.ndarray) -> tuple[float, float]:
    from core.photo.find import find_person

    t0 = time.perf_counter()
    found = find_person(det, rgb)
    t1 = time.perf_counter()
    if found.person is not None:
        from core.photo.repair import solve_detected

        cam = default_camera(solver.ch, rgb.shape[1], rgb.shape[0])
        solve_detected(solver, detected_set(solver.ch, found.person, cam))
    return t1 - t0, time.perf_counter() - t1


def _stats(rows: list[tuple[float, float]]) -> dict:
    d = np.array([r[0] for r in rows])
    s = np.array([r[1] for r in rows])
    t = d + s
    return {
        "detect_median_s": round(float(np.median(d)), 3),
        "solve_median_s": round(float(np.median(s)), 3),
        "median_s": round(float(np.median(t)), 3),
        "p95_s": round(float(np.percentile(t, 95)), 3),
    }


def bench_detect(ch, prior, photos: list[Path], max_seconds: float = 10.0) -> dict:
    solver = Solver(ch, prior, SolveOptions(max_seconds=max_seconds, candidates=10))
    shipped, base = [], []
    with D.BlazePose() as det, D.BlazePose(max_people=1) as old:
        rgb = D.read_rgb(photos[0])  # warm-up: the graphs, the solver's first solve
        pose_photo(det, solver, rgb, default_camera(ch, rgb.shape[1], rgb.shape[0]))
        _baseline(old, solver, rgb)
        for p in photos:
            rgb = D.read_rgb(p)
            shipped.append(_shipped(det, solver, rgb))
            base.append(_baseline(old, solver, rgb))
    a, b = _stats(shipped), _stats(base)
    return {
        "photos": len(photos),
        "shipped": a,
        "baseline": b,
        "ratio": round(a["median_s"] / b["median_s"], 3) if b["median_s"] else None,
    }
