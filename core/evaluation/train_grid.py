"""Model selection for ``posetrace train-grid``: train every (K, d, ...) of a grid and rank
them by held-out log-likelihood and, optionally, by the paper's Table-1 reconstruction
test (:mod:`core.evaluation.evaluate`), the criterion that decides the choices the
log-likelihood cannot compare (feature layouts, per-component Psi)."""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.body.skeleton import Character
from core.data.dataset import PoseDatabase, train_test_split
from core.errors import DatasetError, PosetraceError
from core.prior.mfa import MFA
from core.training.train import (
    LAYOUTS,
    PSI_MODES,
    IterationCallback,
    TrainConfig,
    TrainingData,
    fit,
    read_sidecar,
    save,
    scores,
    sidecar_path,
)
from core.util.fileio import atomic_write_text


@dataclass
class GridRow:
    cfg: TrainConfig
    info: dict
    recon: dict | None = None  # {"MFA": cm, "IK": cm, "MFA_median": cm, ...}


def grid_configs(
    components: Sequence[int],
    factors: Sequence[int],
    features: Sequence[str] = ("q",),
    psi: Sequence[str] = ("shared",),
    psi_floors: Sequence[float] = (1e-4,),
    *,
    max_iter: int = 100,
    seeds: Sequence[int] = (0,),
    n_jobs: int | None = None,
) -> list[TrainConfig]:
    """Every combination, in a stable order."""
    for f in features:
        if f not in LAYOUTS:
            raise DatasetError(f"--features must be among {', '.join(LAYOUTS)}, got {f!r}")
    for s in psi:
        if s not in PSI_MODES:
            raise DatasetError(f"--psi must be among {', '.join(PSI_MODES)}, got {s!r}")
    for v in psi_floors:
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise DatasetError(f"--psi-floor must be > 0, got {v!r}")
    return [
        TrainConfig(K, d, max_iter, 1e-3, f, s == "shared", seed, n_jobs, float(fl))
        for f, s, fl, K, d, seed in itertools.product(
            features, psi, psi_floors, components, factors, seeds
        )
    ]


def _same_config(info: dict, cfg: TrainConfig, data: TrainingData) -> bool:
    return (
        info.get("n_components") == cfg.n_components
        and info.get("n_factors") == cfg.n_factors
        and info.get("features") == cfg.features
        and info.get("psi") == cfg.psi
        and info.get("max_iter") == cfg.max_iter
        and info.get("seed") == cfg.seed
        and info.get("psi_floor") == cfg.psi_floor
        and not info.get("interrupted", False)
        and info.get("split", {}).get("train_poses") == len(data.train)
        and info.get("split", {}).get("validation_subjects", []) == sorted(data.validation_subjects)
        and info.get("data", {}).get("frames") == len(data.db)
    )


def grid(
    data: TrainingData,
    ch: Character,
    configs: Sequence[TrainConfig],
    out_dir: str | os.PathLike,
    *,
    recon_n: int = 0,
    recon_seed: int = 0,
    log: Callable[[str], None] | None = None,
    callback_factory: Callable[[TrainConfig], IterationCallback | None] | None = None,
) -> list[GridRow]:
    """Fit (or reuse from ``out_dir``) every configuration; score held-out poses and,
    with ``recon_n`` > 0, the Table-1 reconstruction error on ``recon_n`` held-out poses
    (the test subjects', or the validation subjects' if ``data`` has some).

    Each model and sidecar is kept in ``out_dir`` (``K70-d5-q-shared.npz`` ...), so an
    interrupted grid resumes where it stopped and the table can be re-printed.
    """
    from core.prior import load_prior

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[GridRow] = []
    for cfg in configs:
        path = out / f"{cfg.label()}-it{cfg.max_iter}-s{cfg.seed}.npz"
        side = sidecar_path(path)
        info = None
        model = None
        if path.is_file() and side.is_file():
            try:
                info = read_sidecar(side)
                if _same_config(info, cfg, data):
                    model = load_prior(path)
                else:
                    info = None
            except (OSError, PosetraceError) as exc:  # a broken entry: fit it again
                if log:
                    log(f"not reusing {path.name}: {exc}")
                info = None
        if model is None:
            if log:
                log(f"fitting {cfg.label()} ({cfg.max_iter} EM iterations max)")
            cb = callback_factory(cfg) if callback_factory else None
            model, info = fit(data, cfg, cb)
            if model.interrupted_:
                raise KeyboardInterrupt
            save(model, info, path)
            info = read_sidecar(side)
        else:
            if log:
                log(f"reusing {path}")
            if "heldout_loglik_median" not in info:  # a sidecar from an older version
                info.update(scores(model, data.with_features(cfg.features)))
                atomic_write_text(side, json.dumps(info, indent=2) + "\n")
        rkey = f"v{RECON_VERSION}-n{recon_n}-s{recon_seed}"
        if data.validation_subjects:
            rkey += "-val" + "+".join(sorted(data.validation_subjects))
        recon = info.get("recon", {}).get(rkey) if recon_n else None
        if recon_n and recon is None:
            if log:
                n = min(recon_n, len(data.test))
                log(f"  Table-1 reconstruction on {n} {data.heldout} poses")
            recon = reconstruction(ch, data.db, model, recon_n, recon_seed, pool=data.test)
            info.setdefault("recon", {})[rkey] = recon
            atomic_write_text(side, json.dumps(info, indent=2) + "\n")
        rows.append(GridRow(cfg, info, recon))
        if log:
            r = f", recon MFA {recon['MFA']} cm / IK {recon['IK']} cm" if recon else ""
            log(
                f"  {cfg.label()}: held-out {info['heldout_loglik_per_pose']}, "
                f"train {info['train_loglik_per_pose']}, {info['iterations']} it, "
                f"{info['training_seconds']} s{r}"
            )
    return rows


#: Key of cached reconstruction results in a sidecar (bump when the protocol changes).
RECON_VERSION = 2


def reconstruction(
    ch: Character,
    db: PoseDatabase,
    model: MFA,
    n_test: int,
    seed: int,
    pool: np.ndarray | None = None,
) -> dict:
    """Table-1 protocol (:func:`core.evaluation.evaluate.table1`: six 3D points, the same solver
    for every method) on ``n_test`` held-out poses, chosen as :func:`core.evaluation.evaluate.run`
    chooses them: per-pose errors (cm) of IK and of the MAP pose under ``model``, both
    started from the model's component means (as ``core.evaluation.evaluate`` does), so models can
    be compared pose by pose (paired differences).

    ``pool``: indices of the poses to draw from (default: the test subjects'; the
    validation subjects' for model selection without the test set)."""
    from core.evaluation.evaluate import EvalConfig, table1

    cfg = EvalConfig(n_test=n_test, seed=seed, sizes=("full",), methods=("IK", "MFA"))
    test = train_test_split(db)[1] if pool is None else np.sort(np.asarray(pool, dtype=np.intp))
    if len(test) == 0:
        raise DatasetError("reconstruction: no held-out poses to test on")
    rng = np.random.default_rng(cfg.seed)
    X = db.pose_vectors[np.sort(rng.choice(test, min(cfg.n_test, len(test)), replace=False))]
    D = ch.n_coords
    starts = [np.concatenate([np.zeros(6), m[:D]]) for m in model.means_]
    errs: dict[str, list[float]] = {"IK": [], "MFA": []}
    ms: list[float] = []
    for x in X:  # one pose at a time: the protocol's own code, per-pose errors kept
        r = table1(cfg, ch, x[None], {"IK": None, "MFA": model}, starts)
        errs["IK"].append(r["IK"]["mean_cm"])
        errs["MFA"].append(r["MFA"]["mean_cm"])
        ms.append(r["MFA"]["median_ms"])
    ik, mfa = np.array(errs["IK"]), np.array(errs["MFA"])
    return {
        "n_test": int(len(X)),
        "seed": int(seed),
        "IK": round(float(ik.mean()), 3),
        "MFA": round(float(mfa.mean()), 3),
        "IK_median": round(float(np.median(ik)), 3),
        "MFA_median": round(float(np.median(mfa)), 3),
        "MFA_ms": round(float(np.median(ms)), 2),
        "MFA_per_pose": [round(float(e), 3) for e in mfa],
        "IK_per_pose": [round(float(e), 3) for e in ik],
    }


def paired_difference(a: dict, b: dict, key: str = "MFA") -> tuple[float, float] | None:
    """Mean and standard error of ``a - b`` over the same test poses (cm)."""
    ea, eb = a.get(f"{key}_per_pose"), b.get(f"{key}_per_pose")
    if not ea or not eb or len(ea) != len(eb) or a.get("seed") != b.get("seed"):
        return None
    d = np.asarray(ea) - np.asarray(eb)
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else 0.0


def grid_markdown(rows: Sequence[GridRow]) -> str:
    """The grid as a markdown table (one row per model)."""
    recon = any(r.recon for r in rows)
    floors = len({r.cfg.psi_floor for r in rows}) > 1
    seeds = len({r.cfg.seed for r in rows}) > 1
    val = any(r.info.get("split", {}).get("heldout") == "validation" for r in rows)
    held = "validation" if val else "held-out"
    head = (
        "| K | d | features | Psi |"
        + (" Psi floor |" if floors else "")
        + (" seed |" if seeds else "")
        + f" iters | conv. | train LL/pose | {held} LL/pose | {held} median | fit s "
        "| s/iter | KB |"
    )
    sep = "|---" * (12 + floors + seeds) + "|"
    ref = None
    if recon:
        head += " MFA cm | IK cm | MFA median cm | MFA - best (SE) cm |"
        sep += "---|---|---|---|"
        scored = [r for r in rows if r.recon]
        ref = min(scored, key=lambda r: r.recon["MFA"]).recon if scored else None
    lines = [head, sep]
    for r in rows:
        i = r.info
        kb = i.get("model_bytes", 0) / 1024
        line = (
            f"| {i['n_components']} | {i['n_factors']} | {i['features']} | {i['psi']} "
            + (f"| {i['psi_floor']:g} " if floors else "")
            + (f"| {i['seed']} " if seeds else "")
            + f"| {i['iterations']} | {'yes' if i['converged'] else 'no'} "
            f"| {i['train_loglik_per_pose']:.2f} | {_fmt(i['heldout_loglik_per_pose'])} "
            f"| {_fmt(i.get('heldout_loglik_median'))} "
            f"| {i['training_seconds']:.0f} | {_fmt(i['seconds_per_iteration'])} | {kb:.0f} |"
        )
        if recon:
            rc = r.recon or {}
            line += (
                f" {_fmt(rc.get('MFA'), 3)} | {_fmt(rc.get('IK'), 3)} "
                f"| {_fmt(rc.get('MFA_median'), 3)} | {_paired(rc, ref)} |"
            )
        lines.append(line)
    return "\n".join(lines)


def _paired(rc: dict, ref: dict | None) -> str:
    d = paired_difference(rc, ref) if rc and ref else None
    if d is None:
        return "-"
    return "best" if rc is ref else f"{d[0]:+.3f} ({d[1]:.3f})"


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}"


def grid_json(rows: Sequence[GridRow]) -> list[dict]:
    return [{"config": asdict(r.cfg), "info": r.info, "recon": r.recon} for r in rows]
