"""``posetrace open`` (the application with files; ``posetrace`` alone starts it
empty), ``posetrace bench drag`` (what one mouse move costs while dragging) and
``posetrace bench window-open`` (the window opening a large session)."""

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

    p = bench.add_parser(
        "window-open",
        help="the window opening a large session store: time to first paint, autosave",
        description="Generates a session store of --photos photos (hard links of the sample "
        "photo, 28 clicks and a pose each; one in 1,000 files missing) and opens it in the "
        "window as `posetrace open` does, offscreen, each run a fresh process: medians of "
        "the time to build the window and to its first paint (window_first_paint_s), of its "
        "autosave after one edit, and the peak memory. --baseline: an older source tree "
        "measured in the same run, interleaved. Prints JSON.",
    )
    p.add_argument("--photos", type=int, default=100_000, help="photos in the store")
    p.add_argument("--repeats", type=int, default=3, help="runs of each (median; default 3)")
    p.add_argument(
        "--json-photos",
        type=int,
        default=0,
        help="also the first N photos as a JSON session (opened and autosaved the same way)",
    )
    p.add_argument(
        "--baseline",
        metavar="DIR",
        help="an older posetrace source tree, measured in the same run (interleaved)",
    )
    p.add_argument("--screenshot", metavar="PNG", help="the window of the last run, as a PNG")
    p.add_argument("--json", action="store_true", help="one line of JSON (default: indented)")
    p.set_defaults(func=cmd_bench_window_open)


def cmd_bench_window_open(args: argparse.Namespace) -> int:
    import sys

    from core.errors import PosetraceError

    if args.photos < 2 or args.repeats < 1 or args.json_photos < 0:
        raise PosetraceError("--photos must be >= 2, --repeats >= 1, --json-photos >= 0")
    from app.window.bench import bench_window_open

    def log(msg: str) -> None:
        print(f"bench: {msg}", file=sys.stderr, flush=True)

    out = bench_window_open(
        args.photos, args.repeats, args.baseline, args.screenshot, args.json_photos, log
    )
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))
    return 0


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
