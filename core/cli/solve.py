"""``posetrace solve``, ``posetrace eval`` and ``posetrace bench solve``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core.cli.args import (
    PRESET_NAMES,
    add_foreign_options,
    add_placement_option,
    add_rest_option,
    joint_map_of,
    load_prior_file,
    positive_float,
)


def register(commands, bench) -> None:
    p = commands.add_parser(
        "solve",
        help="solve a constraint set (JSON) for the most natural pose; write BVH/JSON",
        description="Reads a constraint set (schema in the README), solves the MAP pose under "
        "the prior and writes it as BVH (and optionally JSON with the pose vector, every "
        "joint's and landmark's world position in metres, each click's solved pixel and "
        "residual, and the energies). A camera without 'R' gets a photo's default "
        "orientation (world Y up = image up; a warning says so). The summary line goes to "
        "stderr.",
    )
    p.add_argument("constraints", help="constraint set JSON")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("-o", "--output", help="output BVH")
    p.add_argument("--json", dest="json_out", help="write the result as JSON here ('-': stdout)")
    p.add_argument("--hypotheses", type=int, default=1, help="return the n best distinct poses")
    p.add_argument(
        "--no-flips",
        action="store_true",
        help="do not search depth-flipped limbs when asked for fewer than 3 poses (faster)",
    )
    p.add_argument(
        "--lowest-energy",
        action="store_true",
        help="answer with the lowest-energy minimum instead of the consensus of the "
        "minima found (the default: closer to the truth on average, docs/evaluation.md)",
    )
    p.add_argument(
        "--try-swap",
        action="store_true",
        help="a detected set (posetrace detect): also solve it with the detector's left and "
        "right exchanged and keep the lower energy (off by default: measured no better, "
        "docs/detect.md)",
    )
    p.add_argument("--unit", choices=["cm", "m"], default="cm", help="BVH length unit")
    p.add_argument(
        "--proportions",
        choices=["figure", "standard"],
        default="figure",
        help="BVH skeleton: the figure's own (fitted) proportions (default) or the standard "
        "adult's, for retargeting",
    )
    add_rest_option(p)
    add_placement_option(p)
    p.add_argument(
        "--preset",
        choices=list(PRESET_NAMES),
        help="the figure's proportions preset (replaces the set's 'proportions')",
    )
    p.add_argument(
        "--fit",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="Fit proportions with the pose (default: the set's, else the preset's; a set "
        "of photo clicks without proportions: the adult's, fitted; --no-fit: the standard "
        "adult)",
    )
    p.add_argument("--start", help="warm start: a JSON result or a pose vector file")
    p.add_argument(
        "--png", help="picture of the pose(s): camera view with the 2D targets, and a side view"
    )
    p.add_argument(
        "--photo",
        help="with --png: draw the camera view over this photo (the camera's image size)",
    )
    p.add_argument(
        "--starts",
        type=int,
        default=10,
        help="cold start: refine this many of the best-aligned component means (default 10; "
        "the interactive default is 3)",
    )
    p.add_argument(
        "--max-seconds",
        type=positive_float,
        default=10.0,
        help="time cap of the search (default 10; a solve normally takes well under 1 s)",
    )
    p.set_defaults(func=cmd_solve)

    p = commands.add_parser(
        "eval",
        help="the paper's Table 1 and the photo case on held-out subjects",
        description="Reconstruction errors of IK, PCA, PPCA, GMM, LPCA and MFA on poses of "
        "subjects the priors were not trained on (see core.evaluation.evaluate).",
    )
    p.add_argument(
        "--data",
        help="pose database .npz or mocap path (default: $POSETRACE_DATA/cmu, else "
        "../shared/data/cmu next to the repository)",
    )
    p.add_argument(
        "--test-data",
        metavar="PATH",
        help="evaluate on these poses instead of --data's held-out subjects: a pose database "
        "or a mocap file/folder/archive (foreign BVH retargeted); the priors train on --data",
    )
    add_foreign_options(p)
    p.add_argument("--model", help="MFA prior for the full database (default: the shipped one)")
    p.add_argument("--quick", action="store_true", help="few test poses, one database size")
    p.add_argument("--sketch", action="store_true", help="the sketch evaluation")
    p.add_argument(
        "--foreign",
        action="store_true",
        help="retargeting on synthetic skeletons of other conventions (bones along local X, "
        "Mixamo rest orientations and elbow hinges, Z up, metres, prefixes, swapped sides, a "
        "quadruped) made from the held-out clips: wrist, ankle and knee error per convention "
        "and the refusals (core.evaluation.foreign_conventions, docs/mocap.md)",
    )
    p.add_argument(
        "--conventions",
        nargs="+",
        metavar="NAME",
        help="with --foreign: only these conventions (default: all)",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        metavar="N",
        help="with --foreign: at most N frames of each clip (default: all)",
    )
    p.add_argument(
        "--diagnose",
        action="store_true",
        help="per pose of the honest and the mismatch photo case: the truth's energy and "
        "reprojection, the minimum warm from the truth, the search's chosen minimum "
        "(core.evaluation.diagnose)",
    )
    p.add_argument(
        "--mismatch",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also the mismatch photo case, a real body's clicks (default: on)",
    )
    p.add_argument(
        "--detect",
        action="store_true",
        help="automatic keypoints (BlazePose): real photos and mannequins (--photos, --n-test)",
    )
    p.add_argument(
        "--effort",
        action="store_true",
        help="the corrections a user still makes after Detect (and the solve): the labelled "
        "photos and mannequin renders with the hard cases, --n-test renders of each kind "
        "(default 12; core.evaluation.effort)",
    )
    p.add_argument(
        "--photos",
        help="labelled photos folder (default: $POSETRACE_DATA/photos, else "
        "../shared/data/photos next to the repository)",
    )
    p.add_argument(
        "--proportions",
        action="store_true",
        help="figures of other proportions (child, heroic, chibi): fixed adult, preset, "
        "preset + Fit proportions (core.evaluation.proportions)",
    )
    p.add_argument("--n-test", type=int, help="number of test poses")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--split",
        choices=["subjects", "frames"],
        default="subjects",
        help="subjects: held-out subjects (default); frames: random held-out frames (diagnostic)",
    )
    p.add_argument(
        "--starts",
        type=int,
        default=3,
        help="cold starts refined per solve, every method (default 3, the interactive "
        "default; posetrace solve uses 10)",
    )
    p.add_argument(
        "--start",
        choices=["multistart", "rest"],
        default="multistart",
        help="common initial pose of every method: best of the MFA component "
        "means (default) or the T-pose",
    )
    p.add_argument(
        "--validation",
        action="store_true",
        help="evaluate on the validation subjects 16 94 127 135 instead of the test subjects "
        "(priors fitted without both): where solver fixes and models are chosen",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        choices=["IK", "PCA", "PPCA", "GMM", "LPCA", "MFA"],
        help="only these methods (default: all six)",
    )
    p.add_argument(
        "--asf",
        help="CMU ASF skeletons for the honest photo case (file, folder or archive; default: "
        "the database's source, else $POSETRACE_DATA/cmu or ../shared/data/cmu)",
    )
    g = p.add_argument_group(
        "honest photo case variants (the per-fix rows of docs/evaluation.md; defaults: what "
        "the window and posetrace solve do)"
    )
    g.add_argument(
        "--click-sigma",
        type=positive_float,
        help="the clicks' sigma, px (default: none of their own, as the window's clicks)",
    )
    g.add_argument(
        "--fit-proportions",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="fit adult proportions in the methods' solves (default: off, as the window) "
        "and the thorough search's (default: on, as posetrace solve)",
    )
    g.add_argument(
        "--click-loss", choices=["l2", "cauchy", "geman-mcclure"], help="the clicks' loss"
    )
    g.add_argument(
        "--search-sigma",
        choices=["misfit", "fixed"],
        default="misfit",
        help="misfit: clicks without a sigma searched at the person's misfit (default); "
        "fixed: at 4 px, each minimum refined at the clicks' own sigma (before issue 28)",
    )
    g.add_argument("--loss-scale", type=positive_float, help="robust loss scale, sigmas (3)")
    g.add_argument("--upright", action="store_true", help="the upright prior on the root")
    g.add_argument("--ground", action="store_true", help="the both-feet-on-the-floor prior")
    g.add_argument(
        "--mirror-training",
        action="store_true",
        help="refit the MFA on the training poses plus their left/right mirror images",
    )
    g.add_argument(
        "--solver-camera",
        choices=["default", "focal", "true"],
        default="default",
        help="diagnostic: the photo's default camera (default), with the true focal, or "
        "the true camera",
    )
    g.add_argument(
        "--photo-hypotheses",
        type=int,
        default=3,
        help="hypotheses of the thorough search (1: no thorough search, faster)",
    )
    p.set_defaults(func=cmd_eval)

    p = commands.add_parser("example", help="reproducible example pictures")
    p.add_argument(
        "what",
        choices=["hypotheses", "sketch", "honest"],
        help="hypotheses: the depth-ambiguity picture (docs/images/hypotheses_example.png, seed 5); "
        "sketch: strokes, Hough segments and solutions (docs/images/sketch_example.png, seed 7); "
        "honest: three honest photo-case poses, photo and side view "
        "(docs/images/honest_cases.png, seed 3)",
    )
    p.add_argument("--asf", help="CMU ASF skeletons (honest; default as posetrace eval's)")
    p.add_argument("-o", "--output", required=True, help="output PNG")
    p.add_argument("--data", help="pose database .npz or mocap path")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("--seed", type=int, help="which held-out pose (default 5 / 7)")
    p.set_defaults(func=cmd_example)

    p = bench.add_parser("solve", help="solve time with 6 and 14 constraints, warm and cold")
    p.add_argument("--json", action="store_true")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("--n", type=int, default=60, help="test poses per case")
    p.add_argument("--backend", choices=["lm", "scipy", "both"], default="lm")
    p.add_argument("--starts", type=int, help="cold starts refined (default: the solver's)")
    p.set_defaults(func=cmd_bench_solve)

    p = bench.add_parser(
        "solve-cap", help="random constraint sets: solves past --max-seconds, finite energies"
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("--n", type=int, default=60, help="random constraint sets")
    p.add_argument("--max-seconds", type=float, default=0.5, help="the solver's time cap")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_bench_solve_cap)


def cmd_solve(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import numpy as np

    from core.body.skeleton import default_character
    from core.errors import ConstraintError, SketchError
    from core.solve.options import SolveOptions
    from core.solve.sketch import rederive_sketches
    from core.solve.solver import Solver
    from core.util.fileio import refuse_overwriting_input

    if args.photo and not args.png:  # before anything is read or written
        raise ConstraintError("--photo draws under the --png picture: give --png too")
    for out_name, what in ((args.output, "BVH"), (args.json_out, "JSON"), (args.png, "picture")):
        refuse_overwriting_input(
            out_name, (args.constraints, args.start, args.photo, args.model), ConstraintError, what
        )
    if args.png and args.photo:  # the photo's header checked before any solve (and decode)
        from core.errors import ImageError
        from core.photo.images import check_image

        if not Path(args.photo).exists():
            raise ConstraintError(f"--photo {args.photo}: no such file")
        try:
            check_image(args.photo)
        except ImageError as exc:
            raise ConstraintError(f"--photo: {exc}") from None
    ch = default_character()
    cset = _load_constraints(args.constraints, ch)
    if args.preset is not None or args.fit is not None:  # the figure from the command line
        from core.body.proportions import Proportions

        p = Proportions.from_preset(args.preset) if args.preset else cset.proportions
        p = p or Proportions()
        cset.set_proportions(p if args.fit is None else p.with_fit(args.fit))
    elif cset.proportions is None and _photo_clicks(cset):
        # photo clicks of a figure of unknown proportions: the adult's, fitted with the
        # pose (docs/evaluation.md: 6.31 -> 6.04 cm on the honest photo case); --no-fit
        # keeps the standard adult
        from core.body.proportions import Proportions

        cset.set_proportions(Proportions.from_preset("adult", fit=True))
    try:  # sketches written by hand or by an older algorithm get their constraints
        rederive_sketches(cset)
    except SketchError as exc:
        raise SketchError(f"{args.constraints}: {exc}") from None
    prior = load_prior_file(args.model)
    x0 = None
    if args.start:
        x0 = _read_start(Path(args.start), ch.n_pose)  # a pose of the figure in the set
    if not cset.enabled():
        raise ConstraintError(
            f"{args.constraints}: no enabled constraints (add at least one, or a sketch)"
        )
    if args.starts < 1:
        raise ConstraintError(f"--starts must be >= 1, got {args.starts}")
    opts = SolveOptions(max_seconds=args.max_seconds, candidates=args.starts)
    if args.lowest_energy:
        opts = replace(opts, consensus_temperature=None)
    if args.hypotheses < 1:
        raise ConstraintError(f"--hypotheses must be >= 1, got {args.hypotheses}")
    # search at least 3 hypotheses (depth flips of the limbs): the best of them has a
    # lower energy than a plain solve more often than not, and the first answer is their
    # consensus (SolveOptions.consensus_temperature; README); --no-flips for the plain
    # solve
    search = args.hypotheses if args.no_flips else max(args.hypotheses, 3)
    solver = Solver(ch, prior, opts)
    from core.photo.repair import has_detections, solve_detected

    detected = has_detections(cset)
    rep = solve_detected(solver, cset, search, try_swap=args.try_swap and detected, x0=x0)
    res = rep.result
    if rep.swapped:
        cset = rep.cset  # the pose solves the set with the detector's sides exchanged
    res = replace(res, hypotheses=res.hypotheses[: args.hypotheses] if args.hypotheses > 1 else [])
    poses = [h.x for h in res.hypotheses] if res.hypotheses else [res.x]
    # the figure's proportions (fitted when the set asks for it): those of the best pose
    # (hypotheses of a fit each have their own; the BVH has one skeleton)
    figure = res.character(ch)
    if args.output:
        from core.retarget.export import write_character_bvh  # only when writing one

        write_character_bvh(
            args.output,
            figure,
            np.array(poses),
            fps=30.0,
            unit=args.unit,
            rest=args.rest,
            proportions=args.proportions,
            placement=args.placement,
        )
    if args.png:
        _solutions_png(args.png, figure, cset, poses, res, args.photo)
    out = res.to_dict(ch)
    _annotate(out, ch, cset, res)
    if args.json_out == "-":
        print(json.dumps(out))
    elif args.json_out:
        from core.util.fileio import atomic_write_text

        atomic_write_text(args.json_out, json.dumps(out, indent=1) + "\n")
    for w in res.warnings:  # numerical trouble the solver went around
        print(f"posetrace: warning: {args.constraints}: {w}", file=sys.stderr)
    if detected:
        _say_detected(args.constraints, rep, solver.prior_energy(res.x))
    terms = ", ".join(f"{k} {v:.3g}" for k, v in res.energies.items())
    clicks = out.get("clicks", [])
    print(
        f"energy {res.energy:.4g} ({terms}); {res.iterations} iterations, "
        f"{res.seconds * 1e3:.1f} ms, {'converged' if res.converged else res.reason}"
        + ("; stopped by the time cap (--max-seconds)" if res.time_limited else "")
        + (f"; {len(poses)} hypotheses" if len(poses) > 1 else "")
        + (_proportions_note(res.proportions, figure) if res.proportions else "")
        + (
            f"; clicks {np.mean([c['residual_px'] for c in clicks]):.2f} px from the pose "
            f"(max {max(c['residual_px'] for c in clicks):.2f})"
            if clicks
            else ""
        ),
        file=sys.stderr,
    )
    return 0


def _load_constraints(path: str, ch):
    """The constraint set, with cameras that give no orientation ('R') placed as a
    photo's default camera (level, world Y up = image up, in front of the figure) and a
    warning: the camera model's own default (R = identity, OpenCV axes) would have
    world Y *down* the image, so an upright person would be solved and exported upside
    down."""
    from core.annotate.posing import default_camera
    from core.errors import ConstraintError
    from core.solve.constraints import ConstraintSet
    from core.util.fileio import read_json

    raw = read_json(path, ConstraintError, "a constraint set")
    cset = ConstraintSet.from_dict(raw, ch, str(path))
    cams = raw.get("cameras", {}) if isinstance(raw, dict) else {}
    for name, cd in cams.items():
        if not isinstance(cd, dict) or "R" in cd:
            continue
        cam = cset.cameras[str(name)]
        d = default_camera(ch, cam.width, cam.height)
        t = cam.t if "t" in cd else d.t
        cset.set_camera(str(name), cam.with_pose(d.R, t))
        print(
            f"{path}: camera {name!r} has no 'R'"
            + ("" if "t" in cd else " and no 't'")
            + ": placed as a photo's default camera (level, world Y up = image up, the "
            "figure in front of it); give 'R' and 't' to say where the camera was",
            file=sys.stderr,
        )
    return cset


def _say_detected(name: str, rep, prior_energy: float) -> None:
    """A detected set's solve: the left/right decision, and a pose unlike a person's."""
    from core.photo.verdict import FOUR_CLICKS, UNLIKE

    if rep.swapped or rep.close:
        what = "exchanged (lower energy)" if rep.swapped else "as detected"
        close = "; a close call: mirror the pose if it faces the wrong way" if rep.close else ""
        print(f"{name}: the detector's left and right {what}{close}", file=sys.stderr)
    if prior_energy > UNLIKE:
        print(
            f"posetrace: warning: {name}: the pose is unlike a person's (prior energy "
            f"{prior_energy:.1f}): a figurine or a drawing needs its proportions (--preset), "
            f"or {FOUR_CLICKS}",
            file=sys.stderr,
        )


def _photo_clicks(cset) -> bool:
    """Whether the set has enabled 2D point clicks (a person clicked on a photo)."""
    from core.solve.constraints import Point2D

    return any(isinstance(c, Point2D) for c in cset.enabled())


def _proportions_note(p, figure) -> str:
    fitted = " fitted" if p.fit else ""
    return f"; proportions {p.preset}{fitted}, {p.heads_tall(figure):.2f} heads tall"


def _annotate(out: dict, ch, cset, res) -> None:
    """Add to the result JSON, for the best pose and each hypothesis: every landmark's
    world position by name, and each 2D click's solved pixel and residual."""
    import numpy as np

    from core.body import kinematics as K
    from core.body.skeleton import LANDMARKS
    from core.solve.constraints import Point2D, point_to_json, resolve_point

    names = list(LANDMARKS)
    clicks = [c for c in cset.enabled() if isinstance(c, Point2D)]

    def fill(d: dict, r) -> None:
        body, x = r.character(ch), r.x  # the figure's own bones (fitted proportions)
        P = K.point_positions(body, x, K.compile_points(body, names))
        d["landmarks"] = {n: [float(v) for v in p] for n, p in zip(names, P, strict=True)}
        if not clicks:
            return
        pts = K.compile_points(body, [resolve_point(body, c.point, c.label) for c in clicks])
        Q = K.point_positions(body, x, pts)
        d["clicks"] = []
        for c, q in zip(clicks, Q, strict=True):
            uv = cset.cameras[c.camera].project(q)
            d["clicks"].append(
                {
                    "id": c.id,
                    "point": point_to_json(c.point),
                    "camera": c.camera,
                    "target": [float(v) for v in c.target],
                    "solved": [float(v) for v in uv],
                    "residual_px": float(np.linalg.norm(uv - np.asarray(c.target, float))),
                    "sigma": c.sigma_value,
                }
            )

    fill(out, res)
    for d, h in zip(out.get("hypotheses", []), res.hypotheses, strict=False):
        fill(d, h)


def _solutions_png(path: str, ch, cset, poses, res, photo: str | None = None) -> None:
    import numpy as np

    from core.errors import ConstraintError
    from core.photo.plot import solutions_png
    from core.solve.constraints import Point2D

    cams = [c.camera for c in cset.enabled() if c.screen]
    cam = cset.cameras[cams[0]] if cams else None
    background = None
    if photo:
        if cam is None:
            raise ConstraintError(
                f"--photo {photo}: the constraint set has no camera to draw it in"
            )
        background = _read_photo(photo, cam)
    tg = (
        [c.target for c in cset.enabled() if isinstance(c, Point2D) and c.camera == cams[0]]
        if cams
        else []
    )
    hyps = res.hypotheses or [res]
    labels = [f"#{i + 1} E={h.energy:.1f}" for i, h in enumerate(hyps)]
    solutions_png(path, ch, poses, cam, np.array(tg) if tg else None, labels, photo=background)


def _read_photo(path: str, cam):
    """The photo as a BGR array, resized to the camera's image size when it differs by a
    uniform scale (a downscaled copy); other sizes are refused (the clicks would not
    fall on it)."""
    import cv2

    from core.errors import ConstraintError, ImageError
    from core.photo.images import read_image

    try:  # the header checked before decoding; EXIF orientation as everywhere else
        img = read_image(path)
    except ImageError as exc:
        raise ConstraintError(f"--photo: {exc}") from None
    h, w = img.shape[:2]
    if (w, h) != (cam.width, cam.height):
        if abs(w * cam.height - h * cam.width) > max(w, h):
            raise ConstraintError(
                f"--photo {path}: {w}x{h} pixels, the camera's image is "
                f"{cam.width}x{cam.height} (another aspect ratio)"
            )
        img = cv2.resize(img, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
    return img


def _read_start(path: Path, n: int):
    import numpy as np

    from core.errors import ConstraintError
    from core.util.fileio import read_json

    d = read_json(path, ConstraintError, "a start pose")
    try:
        v = d["pose"] if isinstance(d, dict) else d
        x = np.asarray(v, dtype=float)
    except (ValueError, KeyError, TypeError) as exc:
        raise ConstraintError(f"{path}: cannot read a start pose ({exc})") from None
    if x.shape != (n,):
        raise ConstraintError(f"{path}: a start pose has {n} numbers, got {x.size}")
    return x


def _eval_foreign(args: argparse.Namespace, db) -> int:
    """``eval --foreign``: core.evaluation.foreign_conventions."""
    from core.body.skeleton import default_character
    from core.errors import DatasetError
    from core.evaluation.foreign_conventions import markdown_table, run_foreign_eval

    if args.max_frames is not None and args.max_frames < 2:
        raise DatasetError(f"--max-frames must be >= 2, got {args.max_frames}")
    res = run_foreign_eval(
        db,
        default_character(),
        max_frames=args.max_frames,
        names=args.conventions,
        data_label=str(args.data or "../shared/data/cmu"),
        log=None if args.json else _stderr,
    )
    print(json.dumps(res) if args.json else markdown_table(res), end="" if not args.json else "\n")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from core.errors import DatasetError
    from core.evaluation.evaluate import EvalConfig, markdown, run

    if args.n_test is not None and args.n_test < 1:
        raise DatasetError(f"--n-test must be >= 1, got {args.n_test}")
    if args.starts < 1:
        raise DatasetError(f"--starts must be >= 1, got {args.starts}")
    db = _eval_database(args.data)
    if args.foreign:
        return _eval_foreign(args, db)
    _check_split(db, args)
    from core.body.skeleton import default_character

    ch = default_character()
    mfa = load_prior_file(args.model)
    skeletons = _skeletons(args, db, ch, log=None if args.json else _stderr)
    log = (lambda m: print(m, file=sys.stderr, flush=True)) if not args.json else None
    if args.effort:
        from core.cli.detect import cmd_eval_effort

        return cmd_eval_effort(args, ch, db, mfa)
    if args.detect:
        from core.cli.detect import cmd_eval_detect

        return cmd_eval_detect(args, ch, db, mfa)
    if args.proportions:
        from core.evaluation.proportions import run_proportions_eval

        res = run_proportions_eval(
            ch,
            db,
            mfa,
            quick=args.quick,
            n_test=args.n_test,
            seed=args.seed,
            starts=args.starts,
            log=log,
        )
        print(json.dumps(res) if args.json else json.dumps(res, indent=1))
        return 0
    test_poses = test_subjects = None
    if args.test_data:  # core.evaluation.foreign: an external test set
        from core.evaluation.foreign import external_test_set

        if args.sketch or args.split != "subjects":
            raise DatasetError("--test-data works with the Table-1 and photo protocols only")
        test_poses, test_subjects, test_info = external_test_set(
            args.test_data,
            ch,
            joint_map=joint_map_of(args),
            rest_frame=args.rest_frame,
            progress=sys.stderr.isatty(),
        )
    if args.sketch:
        from core.evaluation.sketch import run_sketch_eval

        if args.validation:
            raise DatasetError("--validation works with the photo protocols, not --sketch")

        res = run_sketch_eval(
            ch,
            db,
            mfa,
            quick=args.quick,
            n_test=args.n_test,
            seed=args.seed,
            log=log,
            skeletons=skeletons,
        )
        print(json.dumps(res) if args.json else json.dumps(res, indent=1))
        return 0
    if args.quick:
        cfg = EvalConfig(
            n_test=25 if args.n_test is None else args.n_test,
            sizes=("5k", "full"),
            gmm_components=8,
            gmm_iterations=30,
            gmm_max_poses=20000,
            seed=args.seed,
            split=args.split,
            start=args.start,
            starts=args.starts,
            validation=args.validation,
            log=log,
        )
    else:
        cfg = EvalConfig(
            n_test=200 if args.n_test is None else args.n_test,
            starts=args.starts,
            seed=args.seed,
            split=args.split,
            start=args.start,
            validation=args.validation,
            log=log,
        )
    if args.methods:
        from dataclasses import replace

        cfg = replace(cfg, methods=tuple(dict.fromkeys(args.methods)))
    cfg = _honest_variant(cfg, args)
    if args.diagnose:
        from core.evaluation.diagnose import table
        from core.evaluation.evaluate import run_diagnose

        if test_poses is not None:
            raise DatasetError("--diagnose works on --data's held-out subjects, not --test-data")
        kinds = ("honest", "mismatch") if args.mismatch else ("honest",)
        res = run_diagnose(cfg, ch, db, mfa, skeletons, kinds)
        if args.json:
            print(json.dumps(res))
        else:
            for key, d in res.items():
                if key != "config":
                    print(f"## {key}\n\n{table(d)}\n")
        return 0
    res = run(cfg, ch, db, mfa, skeletons, test_poses=test_poses, test_subjects=test_subjects)
    if test_poses is not None:
        res["config"]["test_data"] = test_info
    if args.json:
        print(json.dumps(res))
    else:
        print(markdown(res))
        keys = (
            "table1",
            "photo",
            "photo_ideal",
            "photo_floor_cm",
            "photo_hypotheses",
            "photo_mismatch",
            "photo_mismatch_floor_cm",
            "photo_mismatch_true_pose",
            "photo_mismatch_hypotheses",
            "mfa_ik_ratio_full",
            "nearest_training_pose_cm",
        )
        print(json.dumps({k: res[k] for k in keys if k in res}))
    return 0


def _honest_variant(cfg, args: argparse.Namespace):
    """The eval's config with the honest case's variants of the command line."""
    from dataclasses import replace

    from core.errors import DatasetError
    from core.solve.options import GroundPrior, UprightPrior

    if getattr(args, "photo_hypotheses", 3) < 1:
        raise DatasetError(f"--photo-hypotheses must be >= 1, got {args.photo_hypotheses}")
    h = cfg.honest
    if getattr(args, "click_sigma", None) is not None:
        h = replace(h, sigma_px=args.click_sigma)
    if getattr(args, "fit_proportions", None) is not None:
        h = replace(
            h, fit_proportions=args.fit_proportions, solve_fit_proportions=args.fit_proportions
        )
    if getattr(args, "click_loss", None):
        h = replace(h, loss=args.click_loss)
    if getattr(args, "loss_scale", None) is not None:
        h = replace(h, loss_scale=args.loss_scale)
    h = replace(h, camera=getattr(args, "solver_camera", "default"))
    from core.evaluation.evaluate import FIXED_SEARCH_SIGMA

    fixed = getattr(args, "search_sigma", "misfit") == "fixed"
    return replace(
        cfg,
        honest=h,
        solver=dict(FIXED_SEARCH_SIGMA) if fixed else {},
        mismatch=bool(getattr(args, "mismatch", True)),
        photo_hypotheses=getattr(args, "photo_hypotheses", 3),
        upright=UprightPrior() if getattr(args, "upright", False) else None,
        ground=GroundPrior() if getattr(args, "ground", False) else None,
        mirror_training=bool(getattr(args, "mirror_training", False)),
    )


def _check_split(db, args: argparse.Namespace) -> None:
    """A database whose subjects cannot be split (foreign clips name none) says what to do."""
    from core.data.dataset import TEST_SUBJECTS, train_test_split
    from core.errors import DatasetError

    if args.split != "subjects":
        return
    train, test = train_test_split(db)
    where = args.data or "the data"
    if len(train) == 0:
        raise DatasetError(
            f"{where}: no training poses: every clip is of a held-out subject "
            f"({' '.join(TEST_SUBJECTS)})"
        )
    if len(test) == 0 and not args.test_data:
        raise DatasetError(
            f"{where}: no poses of the held-out subjects ({' '.join(TEST_SUBJECTS)}): "
            "evaluate on other poses with --test-data PATH"
        )


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _skeletons(args: argparse.Namespace, db, ch, log=None) -> dict:
    """The evaluated subjects' own skeletons (for the honest photo case); none (with a
    message) when no ASF files can be found."""
    from core.data.dataset import TEST_SUBJECTS
    from core.data.subjects import default_asf_source, load_subject_characters
    from core.evaluation.evaluate import VALIDATION_SUBJECTS

    src = Path(args.asf) if getattr(args, "asf", None) else default_asf_source(db.provenance)
    if src is None or not src.exists():
        if getattr(args, "asf", None):
            from core.errors import DatasetError

            raise DatasetError(f"{args.asf}: no such file or folder (--asf)")
        if log:
            log("no CMU ASF skeletons found (--asf): the honest photo case is skipped")
        return {}
    subjects = VALIDATION_SUBJECTS if getattr(args, "validation", False) else TEST_SUBJECTS
    return load_subject_characters(src, subjects, ch)


def _eval_database(path: str | None):
    from core.body.skeleton import default_character
    from core.data.dataset import load_or_build
    from core.errors import DatasetError

    if path is None:
        from core.resources import data_dir

        cand = data_dir("cmu")
        if not cand.exists():
            raise DatasetError(
                f"no --data given and {cand} does not exist: pass a pose database or mocap path"
            )
        path = str(cand)
    return load_or_build(path, default_character(), fps=30.0, progress=sys.stderr.isatty())


def cmd_example(args: argparse.Namespace) -> int:
    from core.body.skeleton import default_character
    from core.evaluation.examples import hypotheses_example

    ch, db, prior = default_character(), _eval_database(args.data), load_prior_file(args.model)
    if args.what == "honest":
        from core.evaluation.examples import honest_example

        seed = 3 if args.seed is None else args.seed
        out = honest_example(args.output, ch, db, prior, _skeletons(args, db, ch), seed=seed)
        print(json.dumps(out))
        return 0
    if args.what == "sketch":
        from core.evaluation.sketch import example_from_database

        seed = 7 if args.seed is None else args.seed
        out = example_from_database(args.output, ch, db, prior, seed=seed)
        out = {k: v for k, v in out.items() if k not in ("joint_px", "orientation_deg")}
        out["png"] = args.output
    else:
        out = hypotheses_example(args.output, ch, db, prior, 5 if args.seed is None else args.seed)
    print(json.dumps(out))
    return 0


def cmd_bench_solve(args: argparse.Namespace) -> int:
    from core.errors import ConstraintError
    from core.evaluation.bench_solve import bench_solve

    if args.starts is not None and args.starts < 1:
        raise ConstraintError(f"--starts must be >= 1, got {args.starts}")
    out = bench_solve(
        load_prior_file(args.model), n=args.n, backend=args.backend, starts=args.starts
    )
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))
    return 0


def cmd_bench_solve_cap(args: argparse.Namespace) -> int:
    from core.errors import ConstraintError
    from core.evaluation.bench_solve_cap import bench_solve_cap

    if args.n < 1 or not args.max_seconds > 0:
        raise ConstraintError("--n must be >= 1 and --max-seconds > 0")
    out = bench_solve_cap(
        load_prior_file(args.model), n=args.n, max_seconds=args.max_seconds, seed=args.seed
    )
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))
    return 0
