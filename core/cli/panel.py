"""``posetrace bench panel``: what the window's feedback costs on every mouse move of a
drag (the constraint list's residuals and the pyqtgraph solver panel)."""

from __future__ import annotations

import argparse
import json


def register(commands, bench) -> None:
    p = bench.add_parser(
        "panel",
        help="the residual list and solver panel: GUI-thread ms per drag update",
        description="Opens the window offscreen on the sample photo with its 14 joints "
        "clicked, drags the left wrist and times, per mouse move, the feedback update "
        "(core.solve.feedback residuals, the constraint list's residual column, the pyqtgraph "
        "bars) and, separately, the solver panel's repaint. Prints medians and p95 as JSON.",
    )
    p.add_argument("--moves", type=int, default=100, help="mouse moves")
    p.add_argument("--json", action="store_true", help="(always JSON; accepted for symmetry)")
    p.set_defaults(func=cmd_bench_panel)


def cmd_bench_panel(args: argparse.Namespace) -> int:
    if args.moves < 2:
        from core.errors import PosetraceError

        raise PosetraceError(f"--moves must be >= 2, got {args.moves}")
    from app.window.bench import bench_panel

    print(json.dumps(bench_panel(args.moves)))
    return 0
