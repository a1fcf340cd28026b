"""How the benchmarks summarise what they time: medians and 95th percentiles, as JSON."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def timing_stats(ms: Sequence[float], worst: bool = False) -> dict:
    """``{"median_ms", "p95_ms"}`` (and ``"max_ms"`` when ``worst``) of times in ms."""
    a = np.asarray(ms, dtype=float)
    out = {
        "median_ms": round(float(np.median(a)), 3),
        "p95_ms": round(float(np.percentile(a, 95)), 3),
    }
    if worst:
        out["max_ms"] = round(float(a.max()), 3)
    return out


def tracking_stats(lag: Sequence[float]) -> dict:
    """``{"median", "p95"}`` of distances in px (how far a dragged point is from the mouse)."""
    a = np.asarray(lag, dtype=float)
    return {"median": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2)}
