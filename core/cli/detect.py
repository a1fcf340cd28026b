"""``posetrace detect PHOTO... -o DIR`` and ``posetrace session detect S.json``: BlazePose
keypoints as constraint sets (see :mod:`core.photo.detect`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from core.cli.args import fraction, open_session, person_choice


def add_detect_options(p: argparse.ArgumentParser) -> None:
    from core.photo.detect import DEFAULT_MIN_CONFIDENCE

    p.add_argument(
        "--min-confidence",
        type=fraction,
        default=DEFAULT_MIN_CONFIDENCE,
        help="landmarks below this confidence are kept but disabled "
        f"(default {DEFAULT_MIN_CONFIDENCE})",
    )
    p.add_argument(
        "--person",
        type=person_choice("largest"),
        default="largest",
        help="who, when several are detected: largest (default) or an index (by size)",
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
        choose,
        install_hint,
        read_rgb,
        to_constraints,
    )
    from core.solve.constraints import ConstraintSet

    if not available():
        raise DetectError(install_hint())
    ch = default_character()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    photos = [Path(p) for p in args.photos]
    names = unique_names([p.stem for p in photos])
    det = BlazePose(max_people=1 if args.person == "largest" else None)
    failed = 0
    with _bar(len(photos), "detect") as bar:
        for photo, name in zip(photos, names, strict=True):
            try:
                rgb = read_rgb(photo)
                people = det.detect(rgb)
                if not people:
                    raise DetectError(f"{photo}: nobody detected")
                p = choose(people, args.person)
                cam = default_camera(ch, rgb.shape[1], rgb.shape[0])
                cset = ConstraintSet(ch, cameras={"photo": cam})
                cset.extend(to_constraints(ch, p, "photo", args.min_confidence, not args.no_depth))
                target = out / f"{name}.json"
                cset.save(target)
            except PosetraceError as exc:
                failed += 1
                bar.write(f"posetrace: error: {exc}", file=sys.stderr)
            else:
                on = sum(1 for c in cset if c.enabled and c.kind == "point2d")
                bar.write(f"{target}: {on} points, {len(people)} people detected")
            bar.update(1)
    det.close()
    print(f"{out}: {len(photos) - failed} constraint sets, {failed} failed")
    return 2 if failed == len(photos) else 1 if failed else 0  # 1: some photos failed


def cmd_session_detect(args: argparse.Namespace) -> int:
    from core.photo.detect import BlazePose, DetectError, available, detect_session, install_hint

    if not available():
        raise DetectError(install_hint())
    s = open_session(args.session, writing=True)
    det = BlazePose(max_people=1 if args.person == "largest" else None)
    with _bar(len(s), "detect") as bar:

        def saved(i: int) -> None:
            s.save()  # atomic, after every photo: an interrupt loses at most this one
            bar.update(1)

        rep = detect_session(
            s, det, args.min_confidence, args.person, not args.no_depth, after_each=saved
        )
        bar.update(len(rep.failed))
    det.close()
    for i, msg in rep.failed.items():
        print(f"posetrace: items[{i}] {s.items[i].image}: {msg}", file=sys.stderr)
    for i in rep.nobody:
        print(f"  items[{i}] {s.items[i].image}: nobody detected", file=sys.stderr)
    n = sum(rep.detected.values())
    print(
        f"{args.session}: {n} detected constraints on {len(rep.detected)} photos, "
        f"{len(rep.nobody)} with nobody, {len(rep.failed)} failed"
    )
    return 1 if rep.failed else 0


def cmd_eval_detect(args: argparse.Namespace, ch, db, prior) -> int:
    """``posetrace eval --detect``: the hook of the eval command (see core.evaluation.detect)."""
    import json

    from app.render.sample_photo import render_mannequin
    from core.data.dataset import train_test_split
    from core.errors import DatasetError
    from core.evaluation.detect import run

    photos = Path(args.photos) if args.photos else Path("..") / "shared" / "data" / "photos"
    if not (photos / "annotations.json").is_file():
        raise DatasetError(f"{photos}: no annotations.json (give --photos)")
    _, test = train_test_split(db)
    n = 50 if args.n_test is None else args.n_test
    rng = np.random.default_rng(args.seed)
    X = db.pose_vectors[np.sort(rng.choice(test, size=min(n, len(test)), replace=False))].copy()
    X[:, [0, 2]] = 0.0

    def render(ch, x, cam):
        return render_mannequin(ch, x, cam, face=True)

    with _bar(25 + len(X), "eval --detect") as bar:
        res = run(ch, prior, photos, X, render, progress=lambda: bar.update(1))
    print(json.dumps(res) if args.json else json.dumps(res, indent=1))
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
