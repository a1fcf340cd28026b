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
    add_placement_option,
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

    p = sub.add_parser(
        "export-json",
        help="write a session as one JSON file (small sessions stay diffable)",
        description="Writes the whole session (a store or JSON) as a JSON session file.",
    )
    p.add_argument("session")
    p.add_argument("-o", "--output", required=True, help="JSON file to write")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_export_json)

    p = sub.add_parser(
        "import-json",
        help="a session store from a JSON session (one row per photo: for big sessions)",
        description="Writes a JSON session's photos into a new session store (SQLite), "
        "whose photo updates cost the same at any size. The JSON file is left as it is.",
    )
    p.add_argument("json_session")
    p.add_argument("-o", "--output", required=True, help="store to write (not .json)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_import_json)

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
        "point on the same joint), on --workers processes or a Dask --cluster. Each "
        "photo's result is saved as it comes (Ctrl-C loses nothing done).",
    )
    p.add_argument("session")
    add_detect_options(p)
    add_worker_options(p)
    p.add_argument("--only-todo", action="store_true", help="only photos not yet posed or skipped")
    p.set_defaults(func=cmd_session_detect)

    p = sub.add_parser(
        "solve",
        help="solve every item with constraints; saves after each one",
        description="Solves each item as `posetrace solve` does (10 cold starts, depth-"
        "flipped limbs searched, the best pose kept) on --workers processes or a Dask "
        "--cluster, stores the pose and marks it posed as each result comes (Ctrl-C or a "
        "crash loses only the photos in flight: --only-todo resumes). Skipped items are "
        "left alone. Exit status 1 when some item failed (each failure is reported).",
    )
    add_worker_options(p)
    p.add_argument("session")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("--only-todo", action="store_true", help="leave posed items as they are")
    p.add_argument(
        "--max-seconds",
        type=positive_float,
        default=10.0,
        help="time cap of each item's search (default 10)",
    )
    p.add_argument(
        "--starts",
        type=int,
        default=10,
        help="cold starts of each item's search (default 10, as posetrace solve)",
    )
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser(
        "review",
        help="what is left to check on each detected photo, worst joints first",
        description="For each photo with detected points and a solved pose: the joints most "
        "likely wrong (check-me scores: the detector's confidence, how far the solve left "
        "its point, how odd its limb's length is), those worth a look, and whether Detect "
        "is unsure (a pose unlike a person's, most joints unsure). Reads the session only.",
    )
    p.add_argument("session")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.set_defaults(func=cmd_review)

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
    add_placement_option(p)
    p.set_defaults(func=cmd_export)


def add_worker_options(p) -> None:
    """``--workers N`` and ``--cluster ADDRESS`` (core.annotate.parallel)."""
    from core.cli.args import positive_int

    p.add_argument(
        "--workers",
        type=positive_int,
        help="worker processes on this machine (default: its cores)",
    )
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786; "
        "docs/sessions.md); the session stays here",
    )


def _proportion_args(p) -> None:
    from core.cli.args import PRESET_NAMES

    p.add_argument(
        "--preset",
        choices=list(PRESET_NAMES),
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
    """Reads each photo's summary only (a store: its row, not its constraint set)."""
    from core.annotate.session import Session

    s = open_session(args.session, writing=False)
    rows = []
    missing = []
    for i in range(len(s)):
        sm = s.items.summary(i)
        gone = not s.resolve_image(i).is_file()
        if gone:
            missing.append(sm.image)
        rows.append(
            {
                "index": i,
                "image": sm.image,
                "status": sm.status,
                "constraints": sm.n_constraints,
                "enabled": sm.n_enabled,
                "keypoints": sm.n_keypoints,
                "posed": sm.has_pose,
                "missing": gone,
                "note": sm.note,
            }
        )
    info = {
        "session": str(s.path),
        "store": "sqlite" if s.store is not None else "json",
        "items": len(s),
        "current": s.current,
        "progress": s.progress(),
        "missing_images": missing,
        "recovery": Session.has_recovery(args.session),
        "photos": rows,
    }
    if args.json:
        print(json.dumps(info))
        return 0
    pr = info["progress"]
    out = [f"{s.path}: {len(s)} photos, " + ", ".join(f"{v} {k}" for k, v in pr.items())]
    for r in rows:
        flag = "  MISSING" if r["missing"] else ""
        out.append(
            f"{r['index']:4d}  {r['status']:7s}  {r['enabled']:3d} constraints  "
            f"{r['image']}{flag}" + (f"  # {r['note']}" if r["note"] else "")
        )
    print("\n".join(out))
    if missing:
        print(f"{len(missing)} image(s) missing: the annotations are kept; move the photos back")
    if info["recovery"]:
        print(f"{Session.autosave_path(args.session).name} is newer: unsaved work to recover")
    return 0


def cmd_export_json(args: argparse.Namespace) -> int:
    from core.errors import SessionError

    out = Path(args.output)
    if out.suffix.lower() != ".json":
        raise SessionError(f"{out}: a JSON session's name ends in .json")
    if out.exists() and not args.force:
        raise SessionError(f"{out}: exists (use --force to overwrite it)")
    s = open_session(args.session, writing=False)
    s.export_json(out)
    print(f"{out}: {len(s)} photos")
    return 0


def cmd_import_json(args: argparse.Namespace) -> int:
    from core.annotate.session import Session
    from core.errors import SessionError

    out = Path(args.output)
    if out.suffix.lower() == ".json":
        raise SessionError(f"{out}: a session store's name does not end in .json")
    if out.exists() and not args.force:
        raise SessionError(f"{out}: exists (use --force to overwrite it)")
    s = Session.load(args.json_session)
    if s.store is not None:
        raise SessionError(f"{args.json_session}: is a session store already")
    s.save(out)
    print(f"{out}: {len(s)} photos")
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
    from core.annotate.batch import SolveSettings, solve_photo, warm_solver
    from core.errors import SessionError

    s = open_session(args.session, writing=True)
    todo = s.solvable(only_todo=args.only_todo)
    if not todo:
        print(f"{args.session}: nothing to solve", file=sys.stderr)
        return 0
    if args.starts < 1:
        raise SessionError(f"--starts must be >= 1, got {args.starts}")
    if args.model:
        load_prior_file(args.model)  # a bad --model is a usage error here, not per photo
    settings = SolveSettings(
        model=str(Path(args.model).resolve()) if args.model else None,
        max_seconds=args.max_seconds,
        starts=args.starts,
    )

    def store(session, i, res) -> bool:
        return session.store_result(
            i, res.rev, pose=res.pose, status=res.status, proportions=res.proportions
        )

    rep = run_on_photos(args, s, todo, "solve", solve_photo, settings, store, warm_solver)
    print(f"{args.session}: {rep.done} posed, {len(rep.failed)} failed; {s.progress()}")
    return 130 if rep.interrupted else 1 if rep.failed or rep.stale else 0


def run_on_photos(args, s, todo, desc, work, settings, store, warm, with_bytes=False):
    """Run a batch job on photos ``todo`` of ``s`` with the command's --workers /
    --cluster, a progress line, and each failure reported (see core.annotate.parallel)."""
    from core.annotate.parallel import Progress, run_batch

    bar = Progress(len(todo), desc)

    def heard(res) -> None:
        if res is not None:
            for w in res.warnings:
                bar.write(f"posetrace: warning: items[{res.index}] {s.items.image(res.index)}: {w}")
        bar.update(1)

    try:
        rep = run_batch(
            s, todo, work, settings, store,
            workers=args.workers, cluster=args.cluster, warm=warm,
            with_bytes=with_bytes, on_result=heard,
        )  # fmt: skip
    finally:
        bar.close()
    for i, msg in sorted(rep.failed.items()):
        print(f"posetrace: items[{i}] {s.items.image(i)}: {msg}", file=sys.stderr)
    for i in rep.stale:
        print(
            f"posetrace: items[{i}] {s.items.image(i)}: changed by another command each time "
            "it was worked on: left as it is (run again with --only-todo)",
            file=sys.stderr,
        )
    if rep.gone:
        print(f"posetrace: {len(rep.gone)} photo(s) removed meanwhile", file=sys.stderr)
    if rep.interrupted:
        print(
            f"posetrace: interrupted after {rep.done} photos ({bar.line()}); the rest stay "
            "to do: run again with --only-todo",
            file=sys.stderr,
        )
    return rep


def cmd_review(args: argparse.Namespace) -> int:
    import json

    from core.annotate.review import review
    from core.solve.solver import Solver

    s = open_session(args.session, writing=False)
    rows = review(s, Solver(s.character, load_prior_file(args.model)))
    if args.json:
        print(json.dumps({"session": str(args.session), "items": rows}))
        return 0
    for r in rows:
        line = f"items[{r['item']}] {r['image']}: {r['verdict']['text']}"
        if r.get("to_check"):
            worst = [c for c in r["checks"] if c["joint"] in r["to_check"]]
            line += ": " + ", ".join(
                f"{c['joint'].replace('_', ' ')} {c['score']:.2f} ({c['why']})" for c in worst
            )
        print(line)
    n = sum(len(r.get("to_check", ())) for r in rows)
    unsure = sum(r["verdict"]["level"] == "unsure" for r in rows)
    print(f"{args.session}: {n} joints to check on {len(rows)} photos; Detect unsure on {unsure}")
    return 0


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
            placement=args.placement,
        )
    print(f"{out}: {len(written)} BVH files ({len(s) - len(written)} photos not posed)")
    return 0
