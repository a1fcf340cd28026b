"""The ``posetrace eval --foreign`` tables of ``docs/mocap.md``, made from its JSON.

``python -m docs.tools.foreign_eval_table BEFORE.json AFTER.json [--fill FILE ...]``:
each file the output of ``posetrace eval --foreign --json`` (before: on the code without
the change; after: with it). Prints both tables, or with ``--fill`` writes them between
the markers ``<!-- eval-foreign:before -->`` / ``<!-- /eval-foreign:before -->`` (and
``after``) of each FILE, so no number is typed by hand.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from core.evaluation.foreign_conventions import markdown_table


def fill(path: Path, parts: dict[str, str]) -> None:
    text = path.read_text()
    found = 0
    for name, body in parts.items():
        pat = re.compile(
            rf"(<!-- eval-foreign:{name} -->\n)(?:.*?\n)?(<!-- /eval-foreign:{name} -->)", re.DOTALL
        )
        text, n = pat.subn(lambda m, b=body: m.group(1) + b + m.group(2), text)
        found += n
    if not found:
        raise SystemExit(f"{path}: no <!-- eval-foreign:before/after --> markers")
    path.write_text(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m docs.tools.foreign_eval_table", description=__doc__
    )
    ap.add_argument("before", type=Path, help="eval --foreign --json on the code before")
    ap.add_argument("after", type=Path, help="eval --foreign --json on the code after")
    ap.add_argument("--fill", type=Path, nargs="*", default=[], help="documents to fill")
    args = ap.parse_args(argv)
    parts = {
        k: markdown_table(json.loads(getattr(args, k).read_text())) for k in ("before", "after")
    }
    if not args.fill:
        print(parts["before"] + "\n" + parts["after"])
    for p in args.fill:
        fill(p, parts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
