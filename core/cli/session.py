"""``posetrace session new|add|info|import-keypoints|solve|export``: batch sessions headless.

Commands that change a session refuse to run while a newer autosave exists beside it
(unsaved work of the application), so they never overwrite it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core.cli.args import (
    add_rest_option,
    fraction,
    load_prior_file,
    open_session,
    person_choice,
    positive_float,
)


def register(commands, bench) -> None:
    top = commands.add_parser(
        "session",
        help="batch annotation sessions: many photos, keypoint import, solve, export",
        description="A session (JSON) holds many photos, each with its constraints and "
        "solved pose. Typical run: new -> import-keypoints -> solve -> export.",
    )
    sub = top.add_subparsers(dest="session_command", metavar="ACTION")
    top.set_defaults(func=lambda args: (top.print_help(), 0)[1])

    p = sub.add_parser("new", help="a new session from images and folders of images")
    p.add_argument("images", nargs="+", help="image files or folders (their images, by name)")
    p.add_argument("-o", "--output", required=True, help="session file to write")
    p.add_argument("--force", action="store_true", help="overwrite an existing session file")
    _proportion_args(p)
    p.set_defaults(func=cmd_new)

    p = sub.add_parser("add", help="add images to a session (duplicates are skipped)")
    p.add_argument("session")
    p.add_argument("images", nargs="+")
    p.set_defaults(func=cmd_add)

    p = sub.add_parser("info", help="items, status counts, missing images")
    p.add_argument("session")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser(
        "import-keypoints",
        help="2D keypoints (COCO or OpenPose JSON, a file or a folder) as constraints",
        description="Imports detector keypoints as point constraints on each photo "
        "(replacing earlier imported ones; the user's own constraints stay). OpenPose "
        "files match photos by name (IMAGE_keypoints.json), COCO by file_name or id.",
    )
    p.add_argument("session")
    p.add_argument("keypoints", help="a keypoint JSON file or a folder of them")
    p.add_argument(
        "--min-confidence",
        type=fraction,
        default=0.3,
        help="drop keypoints below this confidence (default 0.3)",
    )
    p.add_argument(
        "--person",
        type=person_choice("largest", "score"),
        default="largest",
        help="who, when several are detected: largest (default), score, or an index",
    )
    p.add_argument(
        "--sigma",
        type=positive_float,
        default=2.0,
        help="pixels for a keypoint of confidence 1 (sigma = this / confidence; default 2)",
    )
    p.set_defaults(func=cmd_import)

    from core.cli.detect import add_detect_options, cmd_session_detect

    p = sub.add_parser(
        "detect",
        help="automatic keypoints (BlazePose) on every photo; saves after each one",
        description="Detects on every photo of the session and replaces its earlier "
        "detected constraints (the user's own clicks stay and win over a detected "
        "point on the same joint). Saves after every photo (Ctrl-C loses nothing).",
    )
    p.add_argument("session")
    add_detect_options(p)
    p.set_defaults(func=cmd_session_detect)

    p = sub.add_parser(
        "solve",
        help="solve every item with constraints; saves after each one",
        description="Solves each item as `posetrace solve` does (10 cold starts, depth-"
        "flipped limbs searched, the best pose kept), stores the pose, marks it posed and "
        "saves the session after every item (Ctrl-C loses nothing). Skipped items are "
        "left alone. Exit status 1 when some item failed (each failure is reported).",
    )
    p.add_argument("session")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("--only-todo", action="store_true", help="leave posed items as they are")
    p.add_argument(
        "--max-seconds",
        type=positive_float,
        default=10.0,
        help="time cap of each item's search (default 10)",
    )
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("export", help="one BVH per posed item, named after its image")
    p.add_argument("session")
    p.add_argument("-o", "--output", required=True, help="output folder (made if missing)")
    p.add_argument("--unit", choices=["cm", "m"], default="cm", help="BVH length unit")
    p.add_argument(
        "--proportions",
        choices=["figure", "standard"],
        default="figure",
        help="each photo's own figure (default) or the standard adult's skeleton",
    )
    add_rest_option(p)
    p.set_defaults(func=cmd_export)


def _proportion_args(p) -> None:
    from core.body.proportions import PRESETS

    p.add_argument(
        "--preset",
        choices=list(PRESETS),
        help="the photos' figure (default: none, the standard adult as in version 1)",
    )
    p.add_argument(
        "--fit",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="Fit proportions with the pose (default: the preset's: off for adult)",
    )


def _bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="photo", file=sys.stderr, disable=None)


def _check_size(s, where) -> None:
    """Refuse, before saving, a session larger than loading accepts (``session add`` made
    a 10,000-photo session into one nothing opens, exit 0)."""
    from core.errors import SessionError
    from core.limits import MAX_SESSION_ITEMS

    if len(s) > MAX_SESSION_ITEMS:
        raise SessionError(
            f"{where}: {len(s):,} photos, more than the {MAX_SESSION_ITEMS:,} a session holds: "
            "nothing written (split the photos into several sessions)"
        )


def cmd_new(args: argparse.Namespace) -> int:
    from core.annotate.session import Session, image_files
    from core.errors import SessionError

    out = Path(args.output)
    if out.exists() and not args.force:
        raise SessionError(f"{out}: exists (use --force to overwrite it)")
    files = image_files(args.images)
    if not files:
        raise SessionError(f"no images in {', '.join(args.images)}")
    s = Session.new()
    if args.preset is not None:
        from core.body.proportions import Proportions

        s.set_default_proportions(Proportions.from_preset(args.preset, fit=args.fit))
    elif args.fit is not None:
        raise SessionError("--fit needs --preset (the figure whose proportions to fit)")
    added = s.add_images(files)
    _check_size(s, out)
    s.save(out)
    dup = len(files) - len(added)
    print(f"{out}: {len(added)} photos" + (f" ({dup} duplicates skipped)" if dup else ""))
    return 0


def cmd_add(args: argparse.Namespace) -> int:
    from core.annotate.session import image_files

    s = open_session(args.session, writing=True)
    files = image_files(args.images)
    added = s.add_images(files)
    _check_size(s, args.session)
    s.save()
    dup = len(files) - len(added)
    print(
        f"{args.session}: {len(added)} photos added, {len(s)} in all"
        + (f" ({dup} duplicates skipped)" if dup else "")
    )
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from core.annotate.session import Session

    s = open_session(args.session, writing=False)
    missing = set(s.missing_images())
    rows = []
    for i, it in enumerate(s.items):
        cons = it.constraints.get("constraints", [])
        rows.append(
            {
                "index": i,
                "image": it.image,
                "status": it.status,
                "constraints": len(cons),
                "enabled": sum(1 for c in cons if c.get("enabled", True)),
                "keypoints": sum(1 for c in cons if c.get("source") == "keypoints"),
                "posed": it.pose is not None,
                "missing": i in missing,
                "note": it.note,
            }
        )
    info = {
        "session": str(s.path),
        "items": len(s),
        "current": s.current,
        "progress": s.progress(),
        "missing_images": [s.items[i].image for i in sorted(missing)],
        "recovery": Session.has_recovery(args.session),
        "photos": rows,
    }
    if args.json:
        print(json.dumps(info))
        return 0
    pr = info["progress"]
    print(f"{s.path}: {len(s)} photos, " + ", ".join(f"{v} {k}" for k, v in pr.items()))
    for r in rows:
        flag = "  MISSING" if r["missing"] else ""
        print(
            f"{r['index']:4d}  {r['status']:7s}  {r['enabled']:3d} constraints  "
            f"{r['image']}{flag}" + (f"  # {r['note']}" if r["note"] else "")
        )
    if missing:
        print(f"{len(missing)} image(s) missing: the annotations are kept; move the photos back")
    if info["recovery"]:
        print(f"{Session.autosave_path(args.session).name} is newer: unsaved work to recover")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    from core.photo.keypoints import import_keypoints

    s = open_session(args.session, writing=True)
    rep = import_keypoints(
        s, args.keypoints, args.min_confidence, person=args.person, sigma_px=args.sigma
    )
    s.save()
    n = sum(rep.imported.values())
    print(f"{args.session}: {n} keypoints into {len(rep.imported)} photos")
    for what, entries in (
        ("no photo in the session", rep.unmatched),
        ("several photos match (not imported)", rep.ambiguous),
        ("nobody detected above the threshold", rep.empty),
    ):
        for e in entries:
            print(f"  {e}: {what}", file=sys.stderr)
    return 0


def cmd_solve(args: argparse.Namespace) -> int:
    from core.annotate.posing import determined
    from core.errors import PosetraceError
    from core.solve.sketch import rederive_sketches
    from core.solve.solver import SolveOptions, Solver

    s = open_session(args.session, writing=True)
    todo = s.solvable(only_todo=args.only_todo)
    if not todo:
        print(f"{args.session}: nothing to solve", file=sys.stderr)
        return 0
    ch = s.character
    solver = Solver(
        ch, load_prior_file(args.model), SolveOptions(max_seconds=args.max_seconds, candidates=10)
    )
    failed = 0
    with _bar(len(todo), "solve") as bar:
        for i in todo:
            try:
                cset = s.constraint_set(i)
                rederive_sketches(cset)
                # as `posetrace solve`: search 3 depth-flip hypotheses, keep the first
                # answer (their consensus)
                res = solver.solve(cset, hypotheses=3)
                # posed: solved with the figure pinned down (the window's rule too); the
                # pose is stored with its figure's (fitted) proportions
                s.set_result(i, res, status="posed" if determined(cset) else "todo")
                for w in res.warnings:
                    bar.write(
                        f"posetrace: warning: items[{i}] {s.items[i].image}: {w}", file=sys.stderr
                    )
            except PosetraceError as exc:
                failed += 1
                bar.write(f"posetrace: items[{i}] {s.items[i].image}: {exc}", file=sys.stderr)
            else:
                s.save()  # atomic, after every item: an interrupt loses at most this one
            bar.update(1)
    print(f"{args.session}: {len(todo) - failed} posed, {failed} failed; {s.progress()}")
    return 1 if failed else 0


def cmd_export(args: argparse.Namespace) -> int:
    s = open_session(args.session, writing=False)
    out = Path(args.output)
    with _bar(s.progress()["posed"], "export") as bar:
        written = s.export_bvhs(
            out,
            unit=args.unit,
            progress=lambda: bar.update(1),
            rest=args.rest,
            proportions=args.proportions,
        )
    print(f"{out}: {len(written)} BVH files ({len(s) - len(written)} photos not posed)")
    return 0
