"""``posetrace open`` (the application with files; ``posetrace`` alone starts it
empty) and ``posetrace bench drag`` (what one mouse move costs while dragging)."""

from __future__ import annotations

import argparse
import json


def register(commands, bench) -> None:
    p = commands.add_parser(
        "open",
        help="start the application with photos or a session",
        description="Start the posetrace window. Images become a new session's photos; a "
        ".json file or a session store is opened as a session.",
    )
    p.add_argument(
        "files", nargs="*", help="photos (png, jpg, ...) or a session (.json, or a store)"
    )
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.set_defaults(func=cmd_open)

    p = bench.add_parser(
        "drag",
        help="one mouse move while dragging a joint: warm solve, 3D view render",
        description="Drags a wrist across the photo with 1, 6 and 14 other clicks held and "
        "times each mouse move: the warm solve (core.annotate.posing, what the window does), a cold "
        "solve per move as the baseline, and the 3D view's render at 640x480 with and "
        "without multisampling (skipped without OpenGL). Prints medians and p95 as JSON.",
    )
    p.add_argument("--moves", type=int, default=60, help="mouse moves per case")
    p.add_argument("--json", action="store_true", help="(always JSON; accepted for symmetry)")
    p.add_argument(
        "--window",
        action="store_true",
        help="also drag in the real window (offscreen Qt), the view through the photo camera "
        "on: GUI-thread ms per mouse move (median, p95, max), idle and while a background "
        "search runs, and the camera view's render ms per frame (overlay_frame_ms)",
    )
    p.set_defaults(func=cmd_bench_drag)


def cmd_open(args: argparse.Namespace) -> int:
    from core.cli.main import start_app

    return start_app(args)


def cmd_bench_drag(args: argparse.Namespace) -> int:
    if args.moves < 2:
        from core.errors import PosetraceError

        raise PosetraceError(f"--moves must be >= 2, got {args.moves}")
    from app.render.bench import bench_render
    from core.body.skeleton import default_character
    from core.evaluation.bench_drag import bench_drag

    out = bench_drag(args.moves)
    out["render"] = bench_render(default_character(), out.pop("render_pose"), args.moves)
    if args.window:
        from app.window.bench import bench_window

        out["window"] = bench_window(args.moves)
    print(json.dumps(out))
    return 0
