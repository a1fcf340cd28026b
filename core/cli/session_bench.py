"""``posetrace bench session|batch|startup``: the batch sessions' costs, printed as JSON
(docs/sessions.md has the numbers and how they were run)."""

from __future__ import annotations

import argparse
import json
import sys


def _sizes(text: str) -> list[int]:
    try:
        out = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers like 1000,10000, got {text!r}"
        ) from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"expected numbers >= 1, got {text!r}")
    return out


def register(commands, bench) -> None:
    p = bench.add_parser(
        "session",
        help="one photo's update, open time and memory at N photos (SQLite store; JSON baseline)",
    )
    p.add_argument(
        "--photos", type=_sizes, default=[1000, 10000, 100000], help="sizes, e.g. 1000,10000"
    )
    p.add_argument("--updates", type=int, default=50, help="updates timed per size (default 50)")
    p.add_argument(
        "--json-max",
        type=int,
        default=10000,
        help="largest size the JSON baseline is measured at (default 10000, the JSON cap)",
    )
    p.add_argument("--json", action="store_true", help="one line of JSON (default: indented)")
    p.set_defaults(func=cmd_bench_session)

    p = bench.add_parser("batch", help="photos per second of session solve: workers and cluster")
    p.add_argument("--workers", type=_sizes, default=[1, 2], help="worker counts, e.g. 1,2")
    p.add_argument("--photos", type=int, default=120, help="photos in the generated session")
    p.add_argument("--no-cluster", action="store_true", help="skip the LocalCluster runs")
    p.add_argument("--max-seconds", type=float, default=10.0, help="each photo's search cap")
    p.add_argument(
        "--repeats", type=int, default=1, help="rounds of every run, interleaved (medians)"
    )
    p.add_argument(
        "--baseline",
        metavar="DIR",
        help="an older posetrace source tree: its one-process session solve, timed in the same run",
    )
    p.add_argument("--json", action="store_true", help="one line of JSON (default: indented)")
    p.set_defaults(func=cmd_bench_batch)

    p = bench.add_parser(
        "startup", help="posetrace --version and a one-photo solve, less the solve"
    )
    p.add_argument("--repeats", type=int, default=5, help="runs of each (median; default 5)")
    p.add_argument(
        "--baseline",
        metavar="DIR",
        help="an older posetrace source tree, measured in the same run (interleaved)",
    )
    p.add_argument("--json", action="store_true", help="one line of JSON (default: indented)")
    p.set_defaults(func=cmd_bench_startup)


def _print(res: dict, one_line: bool) -> int:
    print(json.dumps(res) if one_line else json.dumps(res, indent=1))
    return 0


def _log(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)


def cmd_bench_session(args: argparse.Namespace) -> int:
    from core.evaluation.bench_session import run

    return _print(run(args.photos, args.updates, json_max=args.json_max, log=_log), args.json)


def render_photo(ch, x, azimuth: float, elevation: float, width: int = 480, height: int = 640):
    """A mannequin in pose ``x`` seen from (azimuth, elevation): (RGB, camera)."""
    from app.render.sample_photo import photo_camera, render_mannequin
    from core.body import kinematics as K

    P, _ = K.world_transforms(ch, x)
    cam = photo_camera(P, width, height, azimuth, elevation)
    return render_mannequin(ch, x, cam, face=True), cam


def cmd_bench_batch(args: argparse.Namespace) -> int:
    from core.evaluation.bench_batch import run

    res = run(
        render_photo,
        args.workers,
        photos=args.photos,
        cluster=not args.no_cluster,
        max_seconds=args.max_seconds,
        baseline=args.baseline,
        log=_log,
        repeats=args.repeats,
    )
    return _print(res, args.json)


def cmd_bench_startup(args: argparse.Namespace) -> int:
    from core.evaluation.bench_startup import run

    return _print(run(args.repeats, args.baseline), args.json)
