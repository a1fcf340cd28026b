"""Shared test helpers for derivatives: central differences and random poses to take
them at (the analytic Jacobians of the constraints and the kinematics are checked
against these)."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np


def central_difference(
    f: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    h: float = 1e-6,
    columns: Iterable[int] | None = None,
) -> np.ndarray:
    """d f / d x at ``x`` by central differences: ``f(x).shape + (k,)``, one column per
    coordinate of ``x`` (or per coordinate in ``columns``)."""
    x = np.asarray(x, dtype=float)
    cols = range(x.size) if columns is None else list(columns)
    out = []
    for i in cols:
        e = np.zeros_like(x)
        e[i] = h
        out.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(out, axis=-1)


def random_pose(ch, rng: np.random.Generator, lean: float = 0.3, spread: float = 0.6):
    """The neutral pose moved a little, turned by ``lean`` (radians, sd) and with every
    joint coordinate drawn uniformly within ``spread`` of its limits."""
    x = ch.neutral_pose()
    x[:3] += rng.normal(0, 0.2, 3)
    x[3:6] = rng.normal(0, lean, 3)
    x[6:] = rng.uniform(ch.lower, ch.upper) * spread
    return x
