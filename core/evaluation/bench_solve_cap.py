"""``posetrace bench solve-cap``: does a solve end within its time cap on any input?

Random constraint sets, as a fuzzer makes them: 1 to 14 constraints of every kind
(2D and 3D points, fixed points, 2D and 3D distances, 2D orientations, 3D directions),
targets half from a natural pose (the prior's samples, seen by a random camera, with
click noise) and half anywhere in the image or within 3 m, sigmas log-uniform from the
documented minimum to 100 times the default, prior weights 0 to 10, 1 or 3 hypotheses
(the CLI's default searches 3). Each solve is timed from the call to the return;
``ratio`` is that time over ``SolveOptions.max_seconds``. Also checked: every energy
of every result is finite, and only :class:`core.errors.ConstraintError` is raised.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LANDMARKS, default_character
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.solve.constraints import (
    DEFAULT_SIGMA,
    ConstraintSet,
    Direction3D,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Point2D,
    Point3D,
    min_sigma,
)
from core.solve.options import SolveOptions, SolveResult
from core.solve.solver import Solver

KINDS = ("point2d", "point3d", "fixed", "distance2d", "distance3d", "orientation2d", "direction3d")


def random_constraint_set(ch, prior, rng: np.random.Generator) -> tuple[ConstraintSet, int]:
    """One random constraint set and the number of hypotheses to ask for."""
    names = list(LANDMARKS)
    x = ch.neutral_pose()
    x[1] = ch.rest_height()
    x[3:6] = rng.normal(0, 0.3, 3) * np.array([0.2, 1.0, 0.2])
    x[6:] = np.clip(prior.sample(1, random_state=rng)[0, : ch.n_coords], ch.lower, ch.upper)
    w, h = 1280, 960
    cam = PinholeCamera.for_image(
        w, h, focal=float(np.hypot(w, h) * rng.uniform(0.5, 3.0)), target=(0.0, 0.9, 0.0)
    )
    cs = ConstraintSet(ch, cameras={"photo": cam}, prior_weight=float(rng.choice([0, 0.1, 1, 10])))
    pts = K.compile_points(ch, names)
    P = K.point_positions(ch, x, pts)
    uv = cam.project(P)
    for _ in range(int(rng.integers(1, 15))):
        kind = str(rng.choice(KINDS))
        a, b = (int(i) for i in rng.choice(len(names), 2, replace=False))
        real = rng.random() < 0.5
        lo, hi = math.log(min_sigma(kind)), math.log(100 * DEFAULT_SIGMA[kind])
        sigma = float(math.exp(rng.uniform(lo, hi)))
        if kind == "point2d":
            t = uv[a] + rng.normal(0, 3, 2) if real else rng.uniform((0, 0), (w, h))
            c = Point2D(point=names[a], target=tuple(t), camera="photo", sigma=sigma)
            c.loss = str(rng.choice(["l2", "l2", "cauchy"]))
        elif kind in ("point3d", "fixed"):
            t = P[a] + rng.normal(0, 0.01, 3) if real else rng.uniform(-3, 3, 3)
            c = (Point3D if kind == "point3d" else Fixed)(
                point=names[a], target=tuple(t), sigma=sigma
            )
        elif kind == "distance2d":
            d = float(np.linalg.norm(uv[a] - uv[b])) if real else float(rng.uniform(0, w))
            c = Distance2D(a=names[a], b=names[b], distance=d, camera="photo", sigma=sigma)
        elif kind == "distance3d":
            d = float(np.linalg.norm(P[a] - P[b])) if real else float(rng.uniform(0, 3))
            c = Distance3D(a=names[a], b=names[b], distance=d, sigma=sigma)
        elif kind == "orientation2d":
            v = uv[b] - uv[a] if real else rng.normal(size=2)
            v = v / max(float(np.linalg.norm(v)), 1e-9) if np.linalg.norm(v) > 1e-9 else (1, 0)
            c = Orientation2D(
                a=names[a], b=names[b], direction=tuple(v), camera="photo", sigma=sigma
            )
        else:
            v = (P[b] - P[a]) @ cam.R.T if real else rng.normal(size=3)
            v = v / float(np.linalg.norm(v)) if np.linalg.norm(v) > 1e-9 else (0, 1, 0)
            c = Direction3D(a=names[a], b=names[b], direction=tuple(v), camera="photo", sigma=sigma)
        cs.add(c)
    return cs, int(rng.choice([1, 3]))


def _finite(r: SolveResult) -> bool:
    vals = [r.energy, *r.energies.values()]
    return all(math.isfinite(v) for v in vals) and all(_finite(h) for h in r.hypotheses)


def bench_solve_cap(prior, n: int = 60, max_seconds: float = 0.5, seed: int = 0) -> dict:
    ch = default_character()
    rng = np.random.default_rng(seed)
    solver = Solver(ch, prior, SolveOptions(max_seconds=max_seconds))
    ratios, errors, refused, nonfinite, limited = [], {}, 0, 0, 0
    for _ in range(n):
        cs, hyp = random_constraint_set(ch, prior, rng)
        t0 = time.perf_counter()
        try:
            r = solver.solve(cs, hypotheses=hyp)
        except ConstraintError:
            refused += 1
            ratios.append((time.perf_counter() - t0) / max_seconds)
            continue
        except Exception as exc:  # what the bench is there to find
            errors[type(exc).__name__] = errors.get(type(exc).__name__, 0) + 1
            continue
        ratios.append((time.perf_counter() - t0) / max_seconds)
        nonfinite += not _finite(r)
        limited += r.time_limited
    past = [v for v in ratios if v > 1.0]
    return {
        "n": n,
        "max_seconds": max_seconds,
        "solved": n - refused - sum(errors.values()),
        "refused_constraint_error": refused,
        "other_exceptions": errors,
        "past_cap": len(past),
        "share_past_cap": round(len(past) / max(len(ratios), 1), 3),
        "past_1_05x": sum(v > 1.05 for v in ratios),
        "worst_ratio": round(max(ratios, default=0.0), 3),
        "median_ratio": round(statistics.median(ratios), 3) if ratios else None,
        "p95_ratio": round(float(np.percentile(ratios, 95)), 3) if ratios else None,
        "time_limited": limited,
        "nonfinite_energies": nonfinite,
        "note": "ratio = wall time of Solver.solve / max_seconds; random constraint sets "
        f"(seed {seed}), 1 or 3 hypotheses",
    }
