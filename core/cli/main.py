"""The ``posetrace`` command line.

Each area keeps its subcommands in a module of :mod:`core.cli.args` exposing
``register(commands, bench)``: ``commands`` is the top-level subparser set and
``bench`` the ``posetrace bench ...`` subparser set. A subcommand stores its
handler as ``func``; a handler returns the process exit code.
Errors caused by user input (:class:`core.errors.PosetraceError`) print one line
and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from core import __version__
from core.errors import PosetraceError

COMMAND_MODULES: tuple[str, ...] = (
    "core.cli.data",
    "core.cli.kinematics",
    "core.cli.solve",
    "core.cli.prior_bench",
    "core.cli.train",
    "core.cli.session",
    "core.cli.session_bench",
    "core.cli.detect",
    "core.cli.app",
    "core.cli.panel",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="posetrace",
        description="Turn a reference photo into a natural 3D full-body pose.",
    )
    parser.add_argument("--version", action="version", version=f"posetrace {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench_parser = commands.add_parser(
        "bench", help="measure speed; prints JSON", description="Benchmarks, printed as JSON."
    )
    bench = bench_parser.add_subparsers(dest="bench_target", metavar="TARGET")
    bench_parser.set_defaults(func=lambda args: _print_help(bench_parser))
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(commands, bench)
    return parser


def _print_help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        return start_app(args)
    try:
        return int(func(args) or 0)
    except PosetraceError as exc:
        print(f"posetrace: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of our output stopped (``... | head -1``): no error
        return _stdout_closed()
    except OSError as exc:  # a file the user named cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"posetrace: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("posetrace: interrupted", file=sys.stderr)
        return 130


def _stdout_closed() -> int:
    """Quietly end as a program whose reader closed the pipe ends on Unix (status 128 +
    SIGPIPE, no message): what is still buffered goes nowhere, not into a second error
    at exit."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return 141


def start_app(args: argparse.Namespace) -> int:
    """With no subcommand: start the application once it exists, else print help."""
    try:
        app_main = importlib.import_module("app.main")
    except ModuleNotFoundError:
        build_parser().print_help()
        return 0
    return int(app_main.run(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
