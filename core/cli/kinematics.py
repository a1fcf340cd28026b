"""``posetrace bench fk``: forward kinematics and Jacobian speed."""

from __future__ import annotations

import argparse
import json
import statistics
import time


def register(commands, bench) -> None:
    p = bench.add_parser("fk", help="FK, FK + Jacobian of 20 points, batched FK throughput")
    p.add_argument("--json", action="store_true", help="print JSON only")
    p.add_argument("--batch", type=int, default=1_000_000, help="poses in the batched run")
    p.add_argument("--repeats", type=int, default=7)
    p.set_defaults(func=cmd_bench_fk)


def bench_fk(batch: int = 1_000_000, repeats: int = 7, seed: int = 0) -> dict:
    """Medians over ``repeats`` runs; poses drawn inside the joint limits."""
    import numpy as np

    from core.body import kinematics as K
    from core.body.skeleton import default_character

    ch = default_character()
    rng = np.random.default_rng(seed)

    def random_poses(n: int) -> np.ndarray:
        X = np.zeros((n, ch.n_pose))
        X[:, :3] = rng.normal(0, 1, (n, 3))
        X[:, 3:6] = rng.normal(0, 1, (n, 3))
        X[:, 6:] = rng.uniform(ch.lower, ch.upper, (n, ch.n_coords))
        return X

    names = list(ch.named_points())
    pts20 = K.compile_points(ch, names[: 20 * 3 : 3])
    X1 = random_poses(64)
    K.forward(ch, X1[0])
    K.world_transforms(ch, X1[0])
    K.point_jacobian(ch, X1[0], pts20)  # compile / warm caches
    K.forward_batch(ch, X1)

    def per_call_us(fn, n: int) -> float:
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for i in range(n):
                fn(X1[i % 64])
            runs.append((time.perf_counter() - t0) / n * 1e6)
        return statistics.median(runs)

    fk_us = per_call_us(lambda x: K.world_transforms(ch, x), 3000)
    fk_numpy_us = per_call_us(lambda x: K.forward(ch, x), 300)
    jac_us = per_call_us(lambda x: K.point_jacobian(ch, x, pts20), 3000)
    XB = random_poses(batch)
    rates = []
    for _ in range(max(3, repeats // 2)):
        t0 = time.perf_counter()
        K.forward_batch(ch, XB)
        rates.append(batch / (time.perf_counter() - t0))
    return {
        "fk_us": round(fk_us, 2),
        "fk_jacobian_us": round(jac_us, 2),
        "fk_numpy_reference_us": round(fk_numpy_us, 2),
        "batch_poses_per_s": round(statistics.median(rates)),
        "points": len(pts20),
        "batch": batch,
        "repeats": repeats,
        "note": "fk_us: compiled FK, world rotations + positions of all 31 joints; "
        "fk_numpy_reference_us: the numpy implementation the tests check against; "
        "fk_jacobian_us: compiled positions + Jacobians of 20 body points (solver path); "
        "batch: compiled, 2 threads",
    }


def cmd_bench_fk(args: argparse.Namespace) -> int:
    out = bench_fk(args.batch, args.repeats)
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))
    return 0
