"""Training-speed benchmark of the MFA prior (``posetrace bench train``).

Times EM iterations on synthetic poses drawn from a fitted-looking MFA with the
shape of real data (the character's D = 38 joint coordinates in radians, the paper's
70 components and 5 factors).
Only the iterations are timed (the median over ``iters``); initialisation is
reported separately. The target is linear in N and at most 10 s per iteration
per million poses on the project's 2-core machine.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from core.prior.mfa import MFA

TARGET_SECONDS_PER_MILLION = 10.0


def synthetic_poses(
    n: int, n_features: int = 38, n_components: int = 70, n_factors: int = 5, seed: int = 0
) -> np.ndarray:
    """``n`` poses from a random MFA scaled like real joint coordinates (radians)."""
    rng = np.random.default_rng(seed)
    D, K, d = n_features, n_components, n_factors
    weights = rng.dirichlet(np.full(K, 5.0))
    means = rng.normal(scale=0.4, size=(K, D))
    loadings = rng.normal(scale=0.12, size=(K, D, d))
    psi = rng.uniform(1e-3, 1e-2, size=D)
    ks = rng.choice(K, size=n, p=weights)
    Q = np.empty((n, D))
    for k in range(K):
        rows = np.flatnonzero(ks == k)
        s = rng.standard_normal((rows.size, d))
        Q[rows] = means[k] + s @ loadings[k].T
    Q += rng.standard_normal((n, D)) * np.sqrt(psi)
    return Q


def bench_train(
    sizes: tuple[int, ...] = (100_000, 200_000, 400_000),
    n_components: int = 70,
    n_factors: int = 5,
    iters: int = 3,
    n_features: int | None = None,
    n_jobs: int | None = None,
    chunk_size: int | None = None,
    seed: int = 0,
) -> dict:
    """Seconds per EM iteration for each data size; returns ``{"rows": [...], ...}``."""
    sizes = tuple(int(n) for n in sizes)
    if n_features is None:  # the character's joint coordinates
        from core.body.skeleton import default_character

        n_features = default_character().n_coords
    Q_all = synthetic_poses(max(sizes), n_features, n_components, n_factors, seed)
    rows = []
    for n in sizes:
        Q = Q_all[:n]
        its: list[float] = []
        kwargs = {} if chunk_size is None else {"chunk_size": int(chunk_size)}
        model = MFA(
            n_components,
            n_factors,
            max_iter=int(iters),
            tol=0.0,
            random_state=seed,
            n_jobs=n_jobs,
            callback=lambda it, ll, s, its=its: its.append(s),
            **kwargs,
        )
        t0 = time.perf_counter()
        model.fit(Q)
        total = time.perf_counter() - t0
        med = float(np.median(its))
        rows.append(
            {
                "n": n,
                "seconds_per_iteration": round(med, 4),
                "seconds_per_million": round(med / n * 1e6, 3),
                "iteration_seconds": [round(s, 4) for s in its],
                "init_seconds": round(total - sum(its), 3),
            }
        )
    per_m = [r["seconds_per_million"] for r in rows]
    return {
        "benchmark": "mfa_train",
        "rows": rows,
        "n_components": n_components,
        "n_factors": n_factors,
        "n_features": n_features,
        "iters": int(iters),
        "n_jobs": n_jobs if n_jobs is not None else os.cpu_count(),
        "chunk_size": model.chunk_size,
        "max_seconds_per_million": max(per_m),
        "target_seconds_per_million": TARGET_SECONDS_PER_MILLION,
        "meets_target": max(per_m) <= TARGET_SECONDS_PER_MILLION,
        "cost_ratio_largest_to_smallest_per_row": round(per_m[-1] / per_m[0], 3),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
    }


#: Option sets compared by :func:`bench_options` (``what`` -> list of MFA kwargs).
OPTION_SETS: dict[str, list[dict]] = {
    "init": [{"init": "paper"}, {"init": "kmeans++"}],
    "psi": [{"shared_psi": True}, {"shared_psi": False}],
    "floor": [{"psi_floor": f} for f in (1e-5, 1e-4, 1e-3, 1e-2)],
}


def bench_options(
    poses: str,
    what: str = "init",
    seeds: tuple[int, ...] = (0, 1, 2),
    n_components: int = 70,
    n_factors: int = 5,
    max_iter: int = 100,
    tol: float = 1e-4,
    log=None,
) -> dict:
    """Held-out log-likelihood per pose of MFA option sets on a real pose database.

    ``poses`` is a database written by :mod:`core.data.dataset`; it is split by subject
    with ``core.data.dataset.train_test_split`` (training never sees a test subject).
    """
    from core.data.dataset import PoseDatabase, train_test_split

    if what not in OPTION_SETS:
        raise ValueError(f"what must be one of {', '.join(OPTION_SETS)}, got {what!r}")
    db = PoseDatabase.load(poses)
    train, test = train_test_split(db)
    Q_train, Q_test = db.poses[train], db.poses[test]
    results = []
    for options in OPTION_SETS[what]:
        runs = []
        for seed in seeds:
            t0 = time.perf_counter()
            m = MFA(
                n_components, n_factors, max_iter=max_iter, tol=tol, random_state=seed, **options
            ).fit(Q_train)
            h = m.log_likelihood_history_
            run = {
                "seed": seed,
                "test": round(m.score(Q_test), 4),
                "train": round(h[-1], 4),
                "first_iteration": round(h[0], 4),
                "n_iter": m.n_iter_,
                "converged": m.converged_,
                "reseeded": int(sum(m.reseed_history_)),
                "seconds": round(time.perf_counter() - t0, 1),
            }
            runs.append(run)
            if log is not None:
                log(f"{options} {run}")
        results.append(
            {
                "options": options,
                "test_mean": round(float(np.mean([r["test"] for r in runs])), 4),
                "train_mean": round(float(np.mean([r["train"] for r in runs])), 4),
                "runs": runs,
            }
        )
    return {
        "benchmark": "mfa_options",
        "what": what,
        "poses": str(poses),
        "n_train": int(len(train)),
        "n_test": int(len(test)),
        "n_features": int(db.poses.shape[1]),
        "n_components": n_components,
        "n_factors": n_factors,
        "max_iter": max_iter,
        "tol": tol,
        "results": results,
    }
