"""``posetrace bench panel``: what the window's feedback costs on every mouse move of a
drag (the constraint list's residuals and the pyqtgraph solver panel)."""

from __future__ import annotations

import argparse
import json
import time


def register(commands, bench) -> None:
    p = bench.add_parser(
        "panel",
        help="the residual list and solver panel: GUI-thread ms per drag update",
        description="Opens the window offscreen on the sample photo with its 14 joints "
        "clicked, drags the left wrist and times, per mouse move, the feedback update "
        "(core.feedback residuals, the constraint list's residual column, the pyqtgraph "
        "bars) and, separately, the solver panel's repaint. Prints medians and p95 as JSON.",
    )
    p.add_argument("--moves", type=int, default=100, help="mouse moves")
    p.add_argument("--json", action="store_true", help="(always JSON; accepted for symmetry)")
    p.set_defaults(func=cmd_bench_panel)


def cmd_bench_panel(args: argparse.Namespace) -> int:
    if args.moves < 2:
        from core.errors import PosetraceError

        raise PosetraceError(f"--moves must be >= 2, got {args.moves}")
    print(json.dumps(bench_panel(args.moves)))
    return 0


def bench_panel(moves: int = 100) -> dict:
    import os

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np

    from core.commands.app import _stats, sample_window_clicked

    app, win = sample_window_clicked()
    app.processEvents()
    p = win.posing
    start = p.landmark_pixels()["left_wrist"]
    path = start + np.outer(np.sin(np.linspace(0, 3 * np.pi, moves)), [60.0, -90.0])
    update, repaint = [], []
    p.begin_drag("left_wrist")
    for q in path:
        # the drag's own solve (posing.drag_to) is the solver's cost, not the panel's:
        # it runs with the window's listeners held, then the update is timed alone
        with p.changed.blocked():
            p.drag_to(q)
        t = time.perf_counter()
        win.update_feedback()
        update.append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        win.solver_panel.repaint()
        win.constraints.viewport().repaint()
        repaint.append(1e3 * (time.perf_counter() - t))
    p.end_drag()
    out = {
        "constraints": len(p.cset),
        "update": _stats(update),
        "repaint": _stats(repaint),
        "moves": moves,
    }
    win.session.path = None
    win.session._saved_revision = win.session._revision  # nothing to ask at exit
    win.stop_processes()
    return out
