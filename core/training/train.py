"""Training the pose prior on the training subjects: ``posetrace train`` and
``posetrace train-grid``.

A model is only as good as what it says about poses it has not seen, so every
model here is fitted on the training subjects of :func:`core.data.dataset.train_test_split`
and scored on the held-out ones, and the numbers travel with the model in a JSON
sidecar (``model.npz`` -> ``model.json``) together with where the data came from.

Model selection (:func:`grid`) ranks (K, d) by held-out log-likelihood per pose.
That number is not comparable across feature layouts (``q`` has D numbers, ``q+up``
D + 3), and per-component Psi changes it for reasons the solver does not care about
(sharper densities along near-constant coordinates), so the grid can also run the
paper's Table-1 reconstruction test (:mod:`core.evaluation.evaluate`: six 3D points, IK against
MFA on the same held-out poses), the criterion that decides those choices.

Choosing a model by its score on the test subjects makes the test numbers optimistic,
so the grid can instead hold out *validation* subjects carved out of the training
subjects (``validation_subjects``): the test subjects are then dropped altogether, the
models are fitted on the remaining training subjects, and every held-out score (the
log-likelihood and the reconstruction) is measured on the validation subjects' poses.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core import __version__
from core.body.skeleton import Character
from core.data.dataset import TEST_SUBJECTS, PoseDatabase, load_or_build, train_test_split
from core.errors import DatasetError, ModelFormatError
from core.prior.features import pose_features
from core.prior.mfa import MFA
from core.util.fileio import atomic_write_text, check_format, read_json

LAYOUTS = ("q", "q+up")
PSI_MODES = ("shared", "per-component")
SIDECAR_VERSION = 1

#: ``callback(iteration, loglik, seconds)`` as in :class:`core.prior.mfa.MFA`.
IterationCallback = Callable[[int, float, float], Any]


@dataclass
class TrainConfig:
    """What ``posetrace train`` fits (defaults: the paper's K = 70, d = 5)."""

    n_components: int = 70
    n_factors: int = 5
    max_iter: int = 100
    tol: float = 1e-3
    features: str = "q"
    shared_psi: bool = True
    seed: int = 0
    n_jobs: int | None = None
    psi_floor: float = 1e-4

    @property
    def psi(self) -> str:
        return PSI_MODES[0] if self.shared_psi else PSI_MODES[1]

    def label(self) -> str:
        floor = "" if self.psi_floor == 1e-4 else f"-floor{self.psi_floor:g}"
        return f"K{self.n_components}-d{self.n_factors}-{self.features}-{self.psi}{floor}"


@dataclass
class TrainingData:
    """A pose database split by subject, with the prior's inputs for one layout."""

    source: str
    db: PoseDatabase
    train: np.ndarray  # indices into db
    test: np.ndarray
    features: str
    X_train: np.ndarray = field(repr=False)
    X_test: np.ndarray = field(repr=False)
    #: Non-empty: ``test`` holds these subjects' poses (carved out of the training
    #: subjects) and the test subjects' poses are in ``excluded`` (neither fitted nor
    #: scored).
    validation_subjects: tuple[str, ...] = ()
    excluded: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))

    @property
    def heldout(self) -> str:
        """What the held-out poses are: ``"test"`` or ``"validation"``."""
        return "validation" if self.validation_subjects else "test"

    def with_features(self, features: str) -> TrainingData:
        if features == self.features:
            return self
        X = self.db.pose_vectors
        return TrainingData(
            self.source,
            self.db,
            self.train,
            self.test,
            features,
            pose_features(X[self.train], features),
            pose_features(X[self.test], features),
            self.validation_subjects,
            self.excluded,
        )


def load_training_data(
    source: str | os.PathLike,
    ch: Character,
    *,
    fps: float | None = None,
    features: str = "q",
    test_subjects: Sequence[str] = TEST_SUBJECTS,
    validation_subjects: Sequence[str] = (),
    progress: bool = False,
    warn: Callable[[str], None] | None = None,
    joint_map=None,
    rest_frame: int | str | None = None,
) -> TrainingData:
    """Load a pose database (``.npz``) or build one from a mocap path (cached), check
    it fits ``ch`` and holds only finite poses, and split it by subject.

    With ``validation_subjects`` (training subjects of the database), the held-out
    poses are theirs, the training poses those of the other training subjects, and the
    test subjects' poses are left out of both (model selection never sees them)."""
    if features not in LAYOUTS:
        raise DatasetError(f"--features must be one of {', '.join(LAYOUTS)}, got {features!r}")
    p = Path(source)
    if not p.exists():
        raise DatasetError(f"{p}: no such file or folder")
    db = load_or_build(
        p,
        ch,
        fps=30.0 if fps is None else fps,
        progress=progress,
        joint_map=joint_map,
        rest_frame=rest_frame,
    )
    if (
        fps is not None
        and p.suffix == ".npz"
        and p.is_file()
        and abs(db.fps - fps) > 1e-6
        and warn is not None
    ):
        warn(f"{p}: the database was built at {db.fps:g} fps; --fps {fps:g} is ignored")
    if db.poses.ndim != 2 or db.poses.shape[1] != ch.n_coords:
        raise DatasetError(
            f"{p}: poses have {db.poses.shape[-1]} joint coordinates, the character has "
            f"{ch.n_coords}: rebuild the database for this character (posetrace data build)"
        )
    if list(map(str, db.coordinate_names)) != list(ch.coord_names):
        raise DatasetError(
            f"{p}: coordinate_names differ from the character's: rebuild the database for "
            "this character (posetrace data build)"
        )
    X = db.pose_vectors
    finite = np.isfinite(X).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise DatasetError(
            f"{p}: pose {i} (clip {db.clip_names[db.clip[i]]}, frame {db.frame[i]}) "
            "contains NaN or inf"
        )
    train, test = train_test_split(db, test_subjects)
    if len(train) == 0:
        raise DatasetError(
            f"{p}: no training poses: every subject is a test subject "
            f"({', '.join(sorted(set(db.subjects.tolist())))})"
        )
    val = tuple(dict.fromkeys(str(s) for s in validation_subjects))
    excluded = np.zeros(0, dtype=np.intp)
    if val:
        present = set(db.subjects.tolist())
        for s in val:
            if s in {str(t) for t in test_subjects}:
                raise DatasetError(
                    f"--validation-subjects: {s} is a test subject "
                    f"({' '.join(map(str, test_subjects))}); pick training subjects"
                )
            if s not in present:
                raise DatasetError(
                    f"{p}: --validation-subjects: no poses of subject {s!r} in the database "
                    f"(training subjects: {' '.join(sorted(set(db.subjects[train].tolist())))})"
                )
        excluded = test
        is_val = np.isin(db.subjects[train], sorted(val))
        train, test = train[~is_val], train[is_val]
        if len(train) == 0:
            raise DatasetError(
                f"{p}: no training poses left: every training subject is a validation subject"
            )
    return TrainingData(
        str(source),
        db,
        train,
        test,
        features,
        pose_features(X[train], features),
        pose_features(X[test], features),
        val,
        excluded,
    )


def make_model(cfg: TrainConfig, callback: IterationCallback | None = None) -> MFA:
    return MFA(
        n_components=cfg.n_components,
        n_factors=cfg.n_factors,
        max_iter=cfg.max_iter,
        tol=cfg.tol,
        init="kmeans++",
        shared_psi=cfg.shared_psi,
        psi_floor=cfg.psi_floor,
        n_jobs=cfg.n_jobs,
        random_state=cfg.seed,
        callback=callback,
    )


def fit(
    data: TrainingData, cfg: TrainConfig, callback: IterationCallback | None = None
) -> tuple[MFA, dict]:
    """Fit an MFA on the training poses and describe it (the sidecar dictionary).

    Ctrl-C during EM keeps the last completed iteration: the model comes back with
    ``interrupted_`` True (and the sidecar says so). Ctrl-C before the first
    iteration completed re-raises ``KeyboardInterrupt``: there is nothing to keep.
    """
    data = data.with_features(cfg.features)
    n = len(data.X_train)
    if n < cfg.n_components:
        raise DatasetError(
            f"{data.source}: {n} training poses (subjects outside the {data.heldout} split), fewer "
            f"than the {cfg.n_components} components asked for"
        )
    per_iter: list[float] = []

    def record(it: int, ll: float, seconds: float) -> Any:
        per_iter.append(seconds)
        return callback(it, ll, seconds) if callback is not None else None

    model = make_model(cfg, record)
    t0 = time.perf_counter()
    try:
        model.fit(data.X_train)
    except KeyboardInterrupt:
        if getattr(model, "n_iter_", 0) < 1:
            raise
    seconds = time.perf_counter() - t0
    model.callback = callback
    info = describe(model, data, cfg, seconds)
    info["seconds_per_iteration"] = round(float(np.median(per_iter)), 3) if per_iter else None
    return model, info


def portable_path(p) -> str | None:
    """A path as a sidecar records it: relative to the working directory (the top of the
    repository when run from there), never this machine's absolute folders."""
    if p is None:
        return None
    import os

    try:
        return os.path.relpath(os.path.abspath(str(p)))
    except ValueError:  # another drive (Windows)
        return os.path.basename(str(p))


def describe(model: MFA, data: TrainingData, cfg: TrainConfig, seconds: float) -> dict:
    """The sidecar: where the data came from, the split, the options, the scores."""
    db = data.db
    history = list(getattr(model, "log_likelihood_history_", []))
    info = {
        "sidecar_version": SIDECAR_VERSION,
        "kind": model.kind,
        "data": {
            "source": portable_path(data.source),
            "built_from": portable_path(db.provenance.get("source")),
            "frames": int(len(db)),
            "fps": float(db.fps),
            "clips": int(len(db.clip_names)),
        },
        "split": _split_info(data),
        "n_components": int(cfg.n_components),
        "n_factors": int(cfg.n_factors),
        "features": cfg.features,
        "n_features": int(model.n_features_in_),
        "psi": cfg.psi,
        "psi_floor": float(model.psi_floor),
        "init": model.init,
        "seed": cfg.seed,
        "max_iter": int(cfg.max_iter),
        "tol": float(cfg.tol),
        "iterations": int(model.n_iter_),
        "converged": bool(model.converged_),
        "interrupted": bool(model.interrupted_),
    }
    info.update(scores(model, data))
    info.update(
        {
            "train_loglik_history_last": round(history[-1], 4) if history else None,
            "training_seconds": round(seconds, 1),  # k-means++ initialisation included
            "seconds_per_iteration": None,  # median over iterations, filled by fit()
            "date": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
            "posetrace_version": __version__,
        }
    )
    return info


def _split_info(data: TrainingData) -> dict:
    """Who was fitted and who was scored. Validation mode: ``heldout`` is
    ``"validation"``, the scored poses are the validation subjects' and the test
    subjects' (``test_*``) were neither fitted nor scored."""
    subj = data.db.subjects
    if not data.validation_subjects:
        return {
            "train_poses": int(len(data.train)),
            "test_poses": int(len(data.test)),
            "train_subjects": sorted(set(subj[data.train].tolist())),
            "test_subjects": sorted(set(subj[data.test].tolist())),
        }
    return {
        "heldout": "validation",
        "train_poses": int(len(data.train)),
        "validation_poses": int(len(data.test)),
        "train_subjects": sorted(set(subj[data.train].tolist())),
        "validation_subjects": sorted(data.validation_subjects),
        "test_poses_excluded": int(len(data.excluded)),
        "test_subjects_excluded": sorted(set(subj[data.excluded].tolist())),
    }


def scores(model: MFA, data: TrainingData) -> dict:
    """Log-likelihood per pose: training (mean) and held-out (mean, median, per subject);
    held out = the test subjects, or the validation subjects in validation mode.

    The held-out mean is dominated by the worst poses (a coordinate whose residual
    variance sits at ``psi_floor`` costs ``0.5 (x / sigma)^2`` nats when a test subject
    does it differently), so the median and the per-subject means are kept too.
    """
    out: dict[str, Any] = {
        "train_loglik_per_pose": round(float(model.score(data.X_train)), 4),
        "heldout_loglik_per_pose": None,
        "heldout_loglik_median": None,
        "heldout_loglik_per_subject": {},
    }
    if len(data.X_test):
        ll = model.score_samples(data.X_test)
        subj = data.db.subjects[data.test]
        out["heldout_loglik_per_pose"] = round(float(ll.mean()), 4)
        out["heldout_loglik_median"] = round(float(np.median(ll)), 4)
        out["heldout_loglik_per_subject"] = {
            str(u): round(float(ll[subj == u].mean()), 3) for u in sorted(set(subj.tolist()))
        }
    return out


def sidecar_path(model_path: str | os.PathLike) -> Path:
    """``model.npz`` -> ``model.json`` (next to it)."""
    return Path(model_path).with_suffix(".json")


_NUMBER = (int, float)
#: Sidecar fields the grid reads back, and their JSON types (None: may be null).
_SIDECAR_FIELDS: dict[str, tuple] = {
    "n_components": (int,),
    "n_factors": (int,),
    "features": (str,),
    "psi": (str,),
    "seed": (int,),
    "iterations": (int,),
    "converged": (bool,),
    "interrupted": (bool,),
    "train_loglik_per_pose": _NUMBER,
    "heldout_loglik_per_pose": _NUMBER,
    "training_seconds": _NUMBER,
    "seconds_per_iteration": (*_NUMBER, type(None)),
}
_SIDECAR_OPTIONAL: dict[str, tuple] = {
    "psi_floor": _NUMBER,
    "max_iter": (int,),
    "heldout_loglik_median": (*_NUMBER, type(None)),
    "model_bytes": (int,),
    "split": (dict,),
    "data": (dict,),
    "recon": (dict,),
}
_RECON_FIELDS = {"MFA": _NUMBER, "IK": _NUMBER, "seed": (int,)}


def read_sidecar(path: str | os.PathLike) -> dict:
    """A model's sidecar as the grid reads it back (to reuse a fitted model): through
    the bounded JSON path, with every field the grid and its table use checked for
    type, so a damaged or hand-edited sidecar is one ModelFormatError naming the file
    and the field (the grid then fits the model again) instead of a KeyError later."""
    d = read_json(path, ModelFormatError, "a model sidecar")

    def bad(field_: str, want: str, v: Any) -> ModelFormatError:
        got = type(v).__name__ if not isinstance(v, (int, float)) else repr(v)
        return ModelFormatError(f"{path}: field {field_!r}: expected {want}, got {got}")

    def check(where: str, v: Any, types: tuple) -> None:
        ok = isinstance(v, types) and not (isinstance(v, bool) and bool not in types)
        if ok and isinstance(v, float) and not math.isfinite(v):
            ok = False
        if not ok:
            raise bad(
                where, " or ".join("null" if t is type(None) else t.__name__ for t in types), v
            )

    check_format(
        d, ModelFormatError, str(path), format=None, versions=SIDECAR_VERSION,
        kind="a model sidecar", version_field="sidecar_version",
    )  # fmt: skip
    for key, types in _SIDECAR_FIELDS.items():
        if key not in d:
            raise ModelFormatError(f"{path}: field {key!r} is missing")
        check(key, d[key], types)
    for key, types in _SIDECAR_OPTIONAL.items():
        if key in d:
            check(key, d[key], types)
    for key in ("split", "data"):
        for sub, v in d.get(key, {}).items():
            if sub in ("train_poses", "test_poses", "frames"):
                check(f"{key}.{sub}", v, (int,))
    subjects = d.get("split", {}).get("validation_subjects", [])
    if not isinstance(subjects, list) or not all(isinstance(u, str) for u in subjects):
        raise bad("split.validation_subjects", "a list of subject names", subjects)
    for rkey, rec in d.get("recon", {}).items():
        check(f"recon.{rkey}", rec, (dict,))
        for f, types in _RECON_FIELDS.items():
            if f not in rec:
                raise ModelFormatError(f"{path}: field 'recon.{rkey}.{f}' is missing")
            check(f"recon.{rkey}.{f}", rec[f], types)
        for f, v in rec.items():
            if f.endswith("_per_pose"):
                check(f"recon.{rkey}.{f}", v, (list,))
                for e in v:
                    check(f"recon.{rkey}.{f}[]", e, _NUMBER)
            elif f not in _RECON_FIELDS:
                check(f"recon.{rkey}.{f}", v, (*_NUMBER, type(None)))
    return d


def save(model: MFA, info: dict, path: str | os.PathLike) -> Path:
    """Write the model (atomic) and its sidecar (atomic); returns the sidecar path."""
    path = Path(path)
    model.save(path)
    info = dict(info)
    info["model_file"] = path.name
    info["model_bytes"] = path.stat().st_size
    info["model_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    side = sidecar_path(path)
    atomic_write_text(side, json.dumps(info, indent=2) + "\n")
    return side
