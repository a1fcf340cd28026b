"""``posetrace train``, ``posetrace train-grid`` and ``posetrace sample``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core.cli.args import add_foreign_options, add_rest_option, joint_map_of, positive_float


def register(commands, bench) -> None:
    p = commands.add_parser(
        "train",
        help="train the MFA pose prior on the training subjects of a pose database",
        description="Fit the mixture-of-factor-analyzers prior by EM on the training subjects "
        "(the test subjects of core.data.dataset are held out and scored) and write the model "
        "(.npz) with a JSON sidecar next to it (same name, .json). Ctrl-C keeps the last "
        "completed EM iteration.",
    )
    p.add_argument("data", help="pose database .npz (posetrace data build) or a mocap path")
    p.add_argument("-o", "--output", required=True, help="model .npz to write")
    _model_options(p)
    p.add_argument(
        "--components", type=int, default=40, help="K (default 40, the shipped prior's; paper: 70)"
    )
    p.add_argument(
        "--factors", type=int, default=8, help="d (default 8, the shipped prior's; paper: 5)"
    )
    p.add_argument(
        "--features",
        choices=["q", "q+up"],
        default="q",
        help="q: joint coordinates; q+up: also the world up vector in the pelvis frame",
    )
    p.add_argument(
        "--psi",
        choices=["per-component", "shared"],
        default="per-component",
        help="one diagonal noise Psi per component (default, the shipped prior's) or one "
        "shared by all (the paper's)",
    )
    p.add_argument(
        "--per-component-psi",
        action="store_const",
        const="per-component",
        dest="psi",
        help=argparse.SUPPRESS,  # the older spelling of --psi per-component
    )
    p.add_argument(
        "--psi-floor",
        type=float,
        default=1e-4,
        help="lower bound of every Psi entry, radians^2 (default 1e-4)",
    )
    p.add_argument("--note", help="free text kept in the sidecar (why this model, ...)")
    p.set_defaults(func=cmd_train)

    p = commands.add_parser(
        "train-grid",
        help="model selection: fit a grid of MFA options, print held-out scores (markdown)",
        description="Fit every combination of --components x --factors x --features x --psi "
        "on the training subjects, score the held-out subjects (log-likelihood per pose) and, "
        "with --recon N, the Table-1 reconstruction error (cm) of IK and MFA on N held-out "
        "poses. With --validation-subjects the test subjects are left out altogether and the "
        "held-out poses are those of the validation subjects (taken out of the training "
        "subjects), so model selection never sees the test set. Models and sidecars are kept "
        "in --out-dir, so a rerun reuses them.",
    )
    p.add_argument("data", help="pose database .npz or a mocap path")
    p.add_argument("--out-dir", required=True, help="folder for the grid's models")
    _model_options(p, multi_seed=True)
    p.add_argument("--components", type=int, nargs="+", default=[40, 70, 100])
    p.add_argument("--factors", type=int, nargs="+", default=[3, 5, 8])
    p.add_argument("--features", nargs="+", choices=["q", "q+up"], default=["q"])
    p.add_argument("--psi", nargs="+", choices=["shared", "per-component"], default=["shared"])
    p.add_argument("--psi-floor", type=float, nargs="+", default=[1e-4])
    p.add_argument("--recon", type=int, default=0, metavar="N", help="Table-1 test on N poses")
    p.add_argument("--recon-seed", type=int, default=0)
    p.add_argument(
        "--validation-subjects",
        nargs="+",
        default=[],
        metavar="S",
        help="training subjects to hold out for validation (the test subjects are dropped)",
    )
    p.add_argument("--json", dest="json_out", help="also write the rows as JSON here")
    p.set_defaults(func=cmd_grid)

    p = commands.add_parser(
        "sample",
        help="random natural poses from a prior, as a BVH sequence (and a PNG grid)",
        description="Draw poses from the prior, clip them to the joint limits, stand them "
        "upright with the lowest foot point on the floor, and write one BVH frame per pose.",
    )
    p.add_argument("--model", help="prior .npz (default: the shipped prior)")
    p.add_argument("-n", type=int, default=16, help="number of poses (default 16)")
    p.add_argument("-o", "--output", required=True, help="output BVH")
    p.add_argument("--png", help="also draw the poses as a stick-figure grid")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument(
        "--fps", type=positive_float, default=1.0, help="BVH frame rate (default 1: a pose/s)"
    )
    p.add_argument("--unit", choices=["cm", "m"], default="cm", help="BVH length unit")
    p.add_argument("--no-clip", action="store_true", help="do not clip to the joint limits")
    add_rest_option(p)
    p.set_defaults(func=cmd_sample)


def _model_options(p: argparse.ArgumentParser, multi_seed: bool = False) -> None:
    p.add_argument("--iters", type=int, default=100, help="maximum EM iterations (default 100)")
    p.add_argument(
        "--fps",
        type=positive_float,
        default=None,
        help="frame rate when building from a mocap path (default 30)",
    )
    add_foreign_options(p)
    if multi_seed:
        p.add_argument("--seed", type=int, nargs="+", default=[0], help="random seeds (default 0)")
    else:
        p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--jobs", type=int, default=None, help="E-step threads (default: all CPUs)")


def _err(msg: str) -> None:
    print(f"posetrace: {msg}", file=sys.stderr, flush=True)


def _check_counts(args: argparse.Namespace, ks, ds) -> None:
    from core.errors import PriorError

    for k in ks:
        if k < 1:
            raise PriorError(f"--components must be >= 1, got {k}")
    for d in ds:
        if d < 1:
            raise PriorError(f"--factors must be >= 1, got {d}")
    if args.iters < 1:
        raise PriorError(f"--iters must be >= 1, got {args.iters}")
    floors = args.psi_floor if isinstance(args.psi_floor, list) else [args.psi_floor]
    for v in floors:
        if not v > 0 or v != v or v == float("inf"):
            raise PriorError(f"--psi-floor must be a finite number > 0, got {v}")


class _Progress:
    """EM progress: a tqdm bar on a terminal, one line per iteration otherwise."""

    def __init__(self, total: int, desc: str):
        self.tty = sys.stderr.isatty()
        self.desc = desc
        self.bar = None
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=f"{desc} k-means++ init", unit="it", leave=True)
        else:
            _err(f"{desc}: k-means++ initialisation")

    def __call__(self, it: int, ll: float, seconds: float) -> None:
        if self.bar is not None:
            self.bar.set_description(self.desc, refresh=False)
            self.bar.set_postfix_str(f"loglik {ll:.4f}, {seconds:.2f} s/it", refresh=False)
            self.bar.update(it - self.bar.n)
        else:
            _err(f"{self.desc}: iteration {it}, loglik {ll:.4f}, {seconds:.2f} s/it")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def cmd_train(args: argparse.Namespace) -> int:
    from core.body.skeleton import default_character
    from core.training import train as T

    _check_counts(args, [args.components], [args.factors])
    out = Path(args.output)
    if out.suffix != ".npz":
        from core.errors import PriorError

        raise PriorError(f"{out}: the model file must end in .npz")
    if not out.parent.is_dir() and str(out.parent):
        raise FileNotFoundError(2, "no such folder", str(out.parent))
    ch = default_character()
    cfg = T.TrainConfig(
        n_components=args.components,
        n_factors=args.factors,
        max_iter=args.iters,
        features=args.features,
        shared_psi=args.psi == "shared",
        seed=args.seed,
        psi_floor=args.psi_floor,
        n_jobs=args.jobs,
    )
    data = T.load_training_data(
        args.data,
        ch,
        fps=args.fps,
        features=cfg.features,
        progress=sys.stderr.isatty(),
        warn=_err,
        joint_map=joint_map_of(args),
        rest_frame=args.rest_frame,
    )
    _err(
        f"training {cfg.label()} on {len(data.train)} poses of "
        f"{len(set(data.db.subjects[data.train].tolist()) - {''})} named subjects "
        f"(held out: {len(data.test)} poses)"
    )
    bar = _Progress(cfg.max_iter, "EM")
    try:
        model, info = T.fit(data, cfg, callback=lambda *a: _iteration(bar, *a))
    except KeyboardInterrupt:
        bar.close()
        _err("interrupted before the first EM iteration completed: nothing saved")
        return 130
    finally:
        bar.close()
    if args.note:
        info["note"] = args.note
    side = T.save(model, info, out)
    held = info["heldout_loglik_per_pose"]
    _err(
        f"wrote {out} ({out.stat().st_size / 1024:.0f} KB) and {side}: {info['iterations']} "
        f"iterations, converged: {info['converged']}, held-out log-likelihood per pose: {held}"
    )
    if info["interrupted"]:
        _err(f"interrupted: saved the model of the last completed iteration ({info['iterations']})")
        return 130
    return 0


def _iteration(bar: _Progress, it: int, ll: float, seconds: float) -> None:
    """Per-iteration hook (a separate function so tests can interrupt training)."""
    bar(it, ll, seconds)


def cmd_grid(args: argparse.Namespace) -> int:
    from core.body.skeleton import default_character
    from core.evaluation import train_grid as G
    from core.training import train as T

    _check_counts(args, args.components, args.factors)
    ch = default_character()
    configs = G.grid_configs(
        args.components,
        args.factors,
        args.features,
        args.psi,
        args.psi_floor,
        max_iter=args.iters,
        seeds=args.seed,
        n_jobs=args.jobs,
    )
    data = T.load_training_data(
        args.data,
        ch,
        fps=args.fps,
        features=configs[0].features,
        validation_subjects=args.validation_subjects,
        warn=_err,
        joint_map=joint_map_of(args),
        rest_frame=args.rest_frame,
    )
    if data.validation_subjects:
        _err(
            f"validation: {len(data.test)} poses of subjects {' '.join(data.validation_subjects)}; "
            f"training on {len(data.train)} poses; {len(data.excluded)} test-subject poses "
            "left out"
        )
    rows = G.grid(
        data,
        ch,
        configs,
        args.out_dir,
        recon_n=args.recon,
        recon_seed=args.recon_seed,
        log=_err,
    )
    print(G.grid_markdown(rows))
    if args.json_out:
        from core.util.fileio import atomic_write_text

        atomic_write_text(args.json_out, json.dumps(G.grid_json(rows), indent=2) + "\n")
    return 0


def cmd_sample(args: argparse.Namespace) -> int:
    import numpy as np

    from core.body.skeleton import default_character
    from core.errors import PriorError
    from core.prior import load_prior
    from core.prior.sample import sample_poses
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.retarget.export import write_character_bvh

    if args.n < 1:
        raise PriorError(f"-n must be >= 1, got {args.n}")
    if not args.fps > 0:
        raise PriorError(f"--fps must be > 0, got {args.fps}")
    ch = default_character()
    prior = load_prior(Path(args.model) if args.model else resource_path(DEFAULT_PRIOR))
    try:
        s = sample_poses(prior, ch, args.n, random_state=args.seed, clip=not args.no_clip)
    except ValueError as exc:  # layout_for: a prior for another character
        raise PriorError(f"{args.model or DEFAULT_PRIOR}: {exc}") from None
    write_character_bvh(args.output, ch, s.X, fps=args.fps, unit=args.unit, rest=args.rest)
    if args.png:
        from core.photo.plot import pose_grid_png

        labels = [
            f"{i}  E={e:.1f}" + (f"  clip {c}" if c else "")
            for i, (e, c) in enumerate(zip(s.energy, s.clipped, strict=True))
        ]
        pose_grid_png(args.png, ch, list(s.X), labels)
    n_clipped = int((s.clipped > 0).sum())
    _err(
        f"wrote {args.n} poses to {args.output}"
        + (f" and {args.png}" if args.png else "")
        + f" (layout {s.layout}; {n_clipped} of {args.n} had coordinates outside the joint "
        f"limits{'' if args.no_clip else ', clipped'}; -log p median {float(np.median(s.energy)):.1f})"
    )
    return 0
