"""``posetrace bench train``: MFA training speed (seconds per EM iteration), as JSON."""

from __future__ import annotations

import argparse
import json


def register(commands: argparse._SubParsersAction, bench: argparse._SubParsersAction) -> None:
    p = bench.add_parser(
        "train",
        help="MFA training speed: seconds per EM iteration at several data sizes",
        description="Time EM iterations of the MFA prior on synthetic poses shaped like real "
        "ones (D = the character's 38 coordinates) and print JSON.",
    )
    p.add_argument("--json", action="store_true", help="print compact one-line JSON only")
    p.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=[100_000, 200_000, 400_000],
        metavar="N",
        help="numbers of poses (default: 100000 200000 400000)",
    )
    p.add_argument("--components", type=int, default=70, help="K (default 70)")
    p.add_argument("--factors", type=int, default=5, help="d (default 5)")
    p.add_argument("--iters", type=int, default=3, help="EM iterations timed per size (default 3)")
    p.add_argument("--jobs", type=int, default=None, help="E-step threads (default: all CPUs)")
    p.add_argument("--chunk-size", type=int, default=None, help="rows per E-step chunk")
    p.set_defaults(func=_run)

    p = bench.add_parser(
        "mfa-options",
        help="held-out log-likelihood of MFA options (init, shared Psi, Psi floor)",
        description="Fit the MFA with each option set on the training subjects of a pose "
        "database (posetrace data build) and score the held-out subjects; prints JSON.",
    )
    p.add_argument("--poses", required=True, help="pose database .npz (posetrace data build)")
    p.add_argument("--what", choices=["init", "psi", "floor"], default="init")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--components", type=int, default=70)
    p.add_argument("--factors", type=int, default=5)
    p.add_argument("--max-iter", type=int, default=100)
    p.add_argument("--json", action="store_true", help="print compact one-line JSON only")
    p.set_defaults(func=_run_options)


def _run(args: argparse.Namespace) -> int:
    from core.errors import PriorError
    from core.evaluation.prior_bench import bench_train

    if min(args.sizes) < args.components or args.iters < 1:
        raise PriorError("bench train: every size must be >= --components and --iters >= 1")
    result = bench_train(
        sizes=tuple(args.sizes),
        n_components=args.components,
        n_factors=args.factors,
        iters=args.iters,
        n_jobs=args.jobs,
        chunk_size=args.chunk_size,
    )
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


def _run_options(args: argparse.Namespace) -> int:
    import sys

    from core.evaluation.prior_bench import bench_options

    result = bench_options(
        args.poses,
        what=args.what,
        seeds=tuple(args.seeds),
        n_components=args.components,
        n_factors=args.factors,
        max_iter=args.max_iter,
        log=None if args.json else (lambda s: print(s, file=sys.stderr, flush=True)),
    )
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0
