"""The 3D view's render time per frame, for ``posetrace bench drag`` (offscreen, EGL)."""

from __future__ import annotations

import time

from core.evaluation.timing import timing_stats


def bench_render(ch, x, moves: int) -> dict:
    try:
        from app.render.render3d import VIEW_HEAD_ALPHA, SkeletonRenderer
        from core.geometry.camera import OrbitCamera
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
                # as the 3D view draws it: the head see-through
                r.render(x, orbit.orbit(k * 0.5, 0.0), head_alpha=VIEW_HEAD_ALPHA)
                ms.append(1e3 * (time.perf_counter() - t))
            res["multisampled" if aa else "dragging"] = timing_stats(ms)
    except RuntimeError as exc:
        return {"skipped": str(exc)}
    finally:
        r.close()
    return res
