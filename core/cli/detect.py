"""``posetrace detect PHOTO... -o DIR`` and ``posetrace session detect S.json``: BlazePose
keypoints as constraint sets (see :mod:`core.photo.detect`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from core.cli.args import fraction, open_session, person_choice


def add_detect_options(p: argparse.ArgumentParser) -> None:
    from core.photo.detect_defaults import DEFAULT_MIN_CONFIDENCE

    p.add_argument(
        "--min-confidence",
        type=fraction,
        default=DEFAULT_MIN_CONFIDENCE,
        help="landmarks below this confidence are unsure: weak (sigma from the confidence) "
        f"or off, as --unsure says (default {DEFAULT_MIN_CONFIDENCE})",
    )
    p.add_argument(
        "--unsure",
        choices=["weak", "off"],
        default="weak",
        help="unsure landmarks: weak constraints (default: the solve repairs around them) "
        "or off (disabled, as before)",
    )
    p.add_argument(
        "--person",
        type=person_choice("auto", "largest"),
        default="auto",
        help="who, when several are detected: auto (default: the most complete, central and "
        "confident person, as an annotator means), largest, or an index (by size)",
    )
    p.add_argument(
        "--no-depth",
        action="store_true",
        help="no 3D limb directions from BlazePose's world landmarks (the depth term)",
    )


def register(commands, bench) -> None:
    p = commands.add_parser(
        "detect",
        help="automatic keypoints (BlazePose): one constraint set per photo",
        description="Detects the people in each photo with MediaPipe BlazePose and writes "
        "DIR/STEM.json, a constraint set on the photo's default camera (as the window "
        "makes it), ready for `posetrace solve`. Written after each photo.",
    )
    p.add_argument("photos", nargs="+", help="image files")
    p.add_argument("-o", "--output", required=True, help="folder for the constraint sets")
    add_detect_options(p)
    p.set_defaults(func=cmd_detect)

    p = bench.add_parser(
        "detect",
        help="detect + solve time per photo (posetrace detect + solve) against the previous path",
        description="Times the detection (the person an annotator means) and the solve (both "
        "left/right assignments) of every photo in a folder, against the previous release's "
        "path (the whole photo's regions, the largest person, one solve) in the same process. "
        "Prints JSON: medians and 95th percentiles per photo.",
    )
    p.add_argument("--json", action="store_true", help="print JSON (the default output too)")
    p.add_argument("--photos", help="a folder of photos (default: ../shared/data/photos)")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.set_defaults(func=cmd_bench_detect)

    p = commands.add_parser(
        "detect-mapping",
        help="fit BlazePose's points onto the character's bones (mannequin renders)",
        description="Renders training-subject poses as mannequins through random cameras, "
        "detects them and fits, per BlazePose point, its offset on a bone (robust least "
        "squares in pixels); then measures the fitted and the starting points on held-out "
        "test-subject renders. Prints JSON (the table of docs/detect.md).",
    )
    p.add_argument("--data", required=True, help="pose database .npz (posetrace data build)")
    p.add_argument("-n", type=int, default=60, help="renders to fit on and to test on (60)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_detect_mapping)


def _bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="photo", file=sys.stderr, disable=None)


def cmd_detect(args: argparse.Namespace) -> int:
    from core.annotate.posing import default_camera
    from core.annotate.session import unique_names
    from core.body.skeleton import default_character
    from core.errors import PosetraceError
    from core.photo.detect import (
        BlazePose,
        DetectError,
        available,
        install_hint,
        read_rgb,
        to_constraints,
    )
    from core.photo.find import find_person
    from core.photo.verdict import verdict
    from core.solve.constraints import ConstraintSet

    if not available():
        raise DetectError(install_hint())
    ch = default_character()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    photos = [Path(p) for p in args.photos]
    names = unique_names([p.stem for p in photos])
    det = BlazePose()
    failed = 0
    with _bar(len(photos), "detect") as bar:
        for photo, name in zip(photos, names, strict=True):
            try:
                rgb = read_rgb(photo)
                found = find_person(det, rgb, args.person)
                if found.person is None:
                    raise DetectError(f"{photo}: nobody detected")
                cam = default_camera(ch, rgb.shape[1], rgb.shape[0])
                cset = ConstraintSet(ch, cameras={"photo": cam})
                cset.extend(
                    to_constraints(
                        ch,
                        found.person,
                        "photo",
                        args.min_confidence,
                        not args.no_depth,
                        args.unsure,
                    )
                )
                target = out / f"{name}.json"
                cset.save(target)
            except PosetraceError as exc:
                failed += 1
                bar.write(f"posetrace: error: {exc}", file=sys.stderr)
            else:
                on = sum(1 for c in cset if c.enabled and c.kind == "point2d")
                said = verdict(found, None, rgb.shape[1], rgb.shape[0])
                bar.write(f"{target}: {on} points; {found.why}")
                if not said.ok:
                    bar.write(f"posetrace: warning: {photo}: {said.text}", file=sys.stderr)
            bar.update(1)
    det.close()
    print(f"{out}: {len(photos) - failed} constraint sets, {failed} failed")
    return 2 if failed == len(photos) else 1 if failed else 0  # 1: some photos failed


def cmd_session_detect(args: argparse.Namespace) -> int:
    from core.annotate.batch import DetectSettings, detect_photo, warm_detector
    from core.cli.session import run_on_photos
    from core.photo.detect import DetectError, available, install_hint

    if not args.cluster and not available():
        raise DetectError(install_hint())
    s = open_session(args.session, writing=True)
    todo = [
        i
        for i in range(len(s))
        if not (args.only_todo and s.items.status(i) in ("posed", "skipped"))
    ]
    settings = DetectSettings(args.min_confidence, args.person, not args.no_depth, args.unsure)
    nobody: list[int] = []
    added: dict[int, int] = {}
    why: dict[int, str] = {}

    def store(session, i, res) -> bool:
        ok = session.store_result(i, res.rev, constraints=res.constraints)
        if ok:
            (nobody.append(i) if res.nobody else added.__setitem__(i, res.added))
            why[i] = res.why
        return ok

    # a cluster's workers may not see this machine's files: they get the photos' bytes
    rep = run_on_photos(
        args, s, todo, "detect", detect_photo, settings, store, warm_detector,
        with_bytes=bool(args.cluster),
    )  # fmt: skip
    for i, text in sorted(why.items()):
        print(f"  items[{i}] {s.items.image(i)}: {text}", file=sys.stderr)
    print(
        f"{args.session}: {sum(added.values())} detected constraints on {len(added)} photos, "
        f"{len(nobody)} with nobody, {len(rep.failed)} failed"
    )
    return 130 if rep.interrupted else 1 if rep.failed or rep.stale else 0


def cmd_eval_detect(args: argparse.Namespace, ch, db, prior) -> int:
    """``posetrace eval --detect``: the hook of the eval command (see core.evaluation.detect)."""
    import json

    from app.render.sample_photo import render_mannequin
    from core.data.dataset import train_test_split
    from core.errors import DatasetError
    from core.evaluation.detect import run
    from core.resources import data_dir

    photos = Path(args.photos) if args.photos else data_dir("photos")
    if not (photos / "annotations.json").is_file():
        raise DatasetError(f"{photos}: no annotations.json (give --photos)")
    _, test = train_test_split(db)
    n = 50 if args.n_test is None else args.n_test
    import numpy as np

    rng = np.random.default_rng(args.seed)
    X = db.pose_vectors[np.sort(rng.choice(test, size=min(n, len(test)), replace=False))].copy()
    X[:, [0, 2]] = 0.0

    def render(ch, x, cam):
        return render_mannequin(ch, x, cam, face=True)

    with _bar(25 + len(X), "eval --detect") as bar:
        res = run(ch, prior, photos, X, render, progress=lambda: bar.update(1))
    print(json.dumps(res) if args.json else json.dumps(res, indent=1))
    return 0


def cmd_bench_detect(args: argparse.Namespace) -> int:
    import json

    from core.body.skeleton import default_character
    from core.cli.args import load_prior_file
    from core.errors import DatasetError
    from core.evaluation.bench_detect import bench_detect, photos_in
    from core.photo.detect import DetectError, available, install_hint

    if not available():
        raise DetectError(install_hint())
    folder = Path(args.photos) if args.photos else Path("..") / "shared" / "data" / "photos"
    photos = photos_in(folder) if folder.is_dir() else []
    if not photos:
        raise DatasetError(f"{folder}: no .jpg or .png photos (give --photos)")
    res = bench_detect(default_character(), load_prior_file(args.model), photos)
    print(json.dumps(res) if args.json else json.dumps(res, indent=1))
    return 0


def cmd_eval_effort(args: argparse.Namespace, ch, db, prior) -> int:
    """``posetrace eval --effort``: the hook of the eval command (core.evaluation.effort)."""
    import json

    from app.render.sample_photo import render_mannequins
    from core.errors import DatasetError
    from core.evaluation.effort import markdown, run
    from core.evaluation.effort_cases import RENDER_KINDS, photo_targets, render_targets

    photos = Path(args.photos) if args.photos else Path("..") / "shared" / "data" / "photos"
    if not (photos / "annotations.json").is_file():
        raise DatasetError(f"{photos}: no annotations.json (give --photos)")
    targets = photo_targets(photos)
    n = 12 if args.n_test is None else args.n_test

    def render(figures, cam):
        return render_mannequins(figures, cam, face=True)

    with _bar(len(targets) + n * len(RENDER_KINDS), "eval --effort") as bar:
        res = run(
            ch,
            prior,
            targets,
            render_targets(ch, db, render, n, args.seed),
            progress=lambda: bar.update(1),
        )
    print(json.dumps(res) if args.json else markdown(res))
    return 0


def cmd_detect_mapping(args: argparse.Namespace) -> int:
    import json

    from app.render.sample_photo import render_mannequin
    from core.body.skeleton import default_character
    from core.data.dataset import PoseDatabase, train_test_split
    from core.evaluation.detect import fit_mapping, mapping_errors, render_samples
    from core.photo.detect import MAPPING, BlazePose

    ch = default_character()
    db = PoseDatabase.load(args.data)
    train, test = train_test_split(db)
    import numpy as np

    rng = np.random.default_rng(args.seed)

    def poses(idx):
        X = db.pose_vectors[np.sort(rng.choice(idx, size=args.n, replace=False))].copy()
        X[:, [0, 2]] = 0.0
        return X

    def render(ch, x, cam):
        return render_mannequin(ch, x, cam, face=True)

    with BlazePose(max_people=1) as det, _bar(2 * args.n, "render + detect") as bar:
        fit_set = render_samples(ch, poses(train), render, det, args.seed, lambda: bar.update(1))
        test_set = render_samples(
            ch, poses(test), render, det, args.seed + 1, lambda: bar.update(1)
        )
    fitted = fit_mapping(ch, fit_set)
    new = {n: {"joint": f["joint"], "offset": f["offset"]} for n, f in fitted.items()}
    res = {
        "fit_renders": len(fit_set),
        "test_renders": len(test_set),
        "fit": fitted,
        "test_median_px": {
            "current": mapping_errors(ch, test_set, MAPPING),
            "fitted": mapping_errors(ch, test_set, new),
        },
        "mapping": new,
    }
    print(json.dumps(res, indent=1))
    return 0
