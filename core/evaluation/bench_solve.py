"""``posetrace bench solve``: solve times with 6 and 14 constraints, warm and cold.

Ground-truth poses are drawn from the prior itself (no raw data needed). "6": the
paper's six 3D point constraints (shoulders, hands, feet). "14": the 14 joints a
person clicks on a photo, as 2D points in the default photo camera (1280 x 960).
Cold: a solve from scratch (best of the component means). Warm: what dragging
does: the previous solution is the start and one target has moved a little (1 cm
in 3D, 6 px in 2D).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS, default_character
from core.evaluation.evaluate import TABLE1_POINTS
from core.geometry.camera import PinholeCamera
from core.solve.constraints import ConstraintSet, Point2D, Point3D
from core.solve.options import SolveOptions
from core.solve.solver import Solver


def _cases(ch, prior, n: int, rng):
    D = ch.n_coords
    Q = prior.sample(n, random_state=rng)[:, :D]
    X = np.zeros((n, ch.n_pose))
    X[:, 1] = ch.rest_height()
    X[:, 3:6] = rng.normal(0, 0.3, (n, 3)) * np.array([0.2, 1.0, 0.2])
    X[:, 6:] = np.clip(Q, ch.lower, ch.upper)
    cam = PinholeCamera.for_image(1280, 960)
    return X, cam


def _p95(v):
    return float(np.percentile(v, 95))


def bench_solve(
    prior, n: int = 60, backend: str = "lm", seed: int = 0, starts: int | None = None
) -> dict:
    ch = default_character()
    rng = np.random.default_rng(seed)
    X, cam = _cases(ch, prior, n, rng)
    out: dict = {}
    backends = ["lm", "scipy"] if backend == "both" else [backend]
    for be in backends:
        opts = SolveOptions(backend=be)
        if starts is not None:  # cold starts refined (default: SolveOptions.candidates)
            opts = SolveOptions(
                backend=be, candidates=starts, align_candidates=max(opts.align_candidates, starts)
            )
        solver = Solver(ch, prior, opts)
        res = {}
        for label, names, kind in (("6", TABLE1_POINTS, "3d"), ("14", PHOTO_JOINTS, "2d")):
            pts = K.compile_points(ch, list(names))
            cold, warm, e_cold = [], [], []
            for x in X:
                cs = ConstraintSet(ch, cameras={"photo": cam})
                P = K.point_positions(ch, x, pts)
                if kind == "3d":
                    ids = [
                        cs.add(Point3D(point=nm, target=t)) for nm, t in zip(names, P, strict=True)
                    ]
                else:
                    y = cam.project(P)
                    ids = [
                        cs.add(Point2D(point=nm, target=t, camera="photo"))
                        for nm, t in zip(names, y, strict=True)
                    ]
                t0 = time.perf_counter()
                r = solver.solve(cs)
                cold.append((time.perf_counter() - t0) * 1e3)
                e_cold.append(r.energy)
                # drag one target a little and re-solve from the previous pose
                c = cs[ids[2]]
                step = np.array([0.01, 0.0, 0.0]) if kind == "3d" else np.array([6.0, 0.0])
                cs.update(c.id, target=np.asarray(c.target) + step)
                t0 = time.perf_counter()
                solver.solve(cs, x0=r.x)
                warm.append((time.perf_counter() - t0) * 1e3)
            res[label] = {
                "warm_median_ms": round(statistics.median(warm), 2),
                "warm_p95_ms": round(_p95(warm), 2),
                "cold_median_ms": round(statistics.median(cold), 2),
                "cold_p95_ms": round(_p95(cold), 2),
                "cold_energy_median": round(statistics.median(e_cold), 3),
            }
        out[be] = res
    result = dict(out[backends[0]])
    if backend == "both":
        result["backends"] = out
    result["n"] = n
    result["note"] = (
        "poses sampled from the prior; warm = previous solution as start after a 1 cm / 6 px "
        "drag of one target; cold = best of the component means"
    )
    return result
