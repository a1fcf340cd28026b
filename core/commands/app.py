"""``posetrace open``: the application with files (``posetrace`` alone starts it empty)."""

from __future__ import annotations

import argparse


def register(commands, bench) -> None:
    p = commands.add_parser(
        "open",
        help="start the application with photos or a session",
        description="Start the posetrace window. Images become a new session's photos; a "
        ".json file is opened as a session.",
    )
    p.add_argument("files", nargs="*", help="photos (png, jpg, ...) or a session .json")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.set_defaults(func=cmd_open)


def cmd_open(args: argparse.Namespace) -> int:
    from core.cli import start_app

    return start_app(args)
