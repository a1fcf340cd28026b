"""``posetrace eval``: the paper's Table 1 and the photo case on held-out subjects.

Protocol (Wei & Chai 2011, Table 1): for each test pose of a held-out subject, six
3D point constraints (both shoulders, both hands, both feet), reconstruct, and
report the mean over all joints of the 3D distance to the ground truth, in cm.
Every method starts from the same initial pose and runs the same optimiser
(:class:`core.solve.solver.Solver`, bounded Levenberg-Marquardt); only the prior
differs:

* IK: no prior;  PCA: optimise in the principal subspace;  PPCA: the subspace
  with its Gaussian prior;  GMM: full-covariance Gaussian mixture;  LPCA: PCA of
  the nearest database poses, found at query time;  MFA: mixture of factor
  analyzers (the paper's prior).

Database sizes: 5,000 random training poses, and all training poses. Priors for
the full database are the shipped models when they exist (the default MFA), the
rest are fitted here and cached.

Ideal photo case (``"photo_ideal"``): the same test poses seen by random plausible
cameras; the 14 joints (motion-capture points) become exact 2D point constraints in
the true camera; error after a similarity alignment to the ground truth (PA-MPJPE,
cm), and the 2D reprojection error.

Honest photo case (``"photo"``, :mod:`core.evaluation.photo`): each test pose on its own
subject's skeleton, annotator-style clicks with noise and left/right swaps, the
photo's default camera instead of the true one; beside it the floor (the model fitted
to the truth in 3D) and the thorough search's hypotheses.

``validation=True`` evaluates on the validation subjects (:data:`VALIDATION_SUBJECTS`,
carved out of the training subjects; the priors are then fitted without them and
without the test subjects): where the solver's fixes are chosen, so the test subjects
play no part in any choice.
"""

from __future__ import annotations

import hashlib
import json
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import MOCAP_PHOTO_POINTS, Character
from core.data.dataset import TEST_SUBJECTS, PoseDatabase, cache_dir, train_test_split
from core.evaluation.mismatch import MismatchConfig
from core.evaluation.photo import HonestConfig
from core.geometry.camera import PinholeCamera, look_at
from core.geometry.metrics import mpjpe, pa_mpjpe
from core.solve.constraints import ConstraintSet, Point2D, Point3D
from core.solve.options import SolveOptions
from core.solve.solver import Solver

METHODS = ("IK", "PCA", "PPCA", "GMM", "LPCA", "MFA")
#: Validation subjects carved out of the training subjects (docs/prior.md): fixes and
#: models are chosen on them, never on the test subjects.
VALIDATION_SUBJECTS: tuple[str, ...] = ("16", "94", "127", "135")
TABLE1_POINTS = (
    "left_shoulder",
    "right_shoulder",
    "left_hand",
    "right_hand",
    "left_ankle",
    "right_ankle",
)


@dataclass
class EvalConfig:
    n_test: int = 200
    seed: int = 0
    sizes: tuple[str, ...] = ("5k", "full")
    methods: tuple[str, ...] = METHODS
    sigma3d: float = 0.003  # metres
    sigma2d: float = 1.0  # pixels
    prior_weight: float = 1.0
    start: str = "multistart"  # "multistart": best of the MFA component means; "rest"
    photo: bool = True
    photo_hypotheses: int = 3  # also solve the photo case with this many hypotheses (MFA)
    gmm_components: int = 20
    gmm_iterations: int = 100
    gmm_max_poses: int | None = None  # fit the GMM on a random subset this large (quick runs)
    mfa_components: int = 70
    mfa_factors: int = 5
    lpca_neighbors: int = 300  # see core.prior.lpca.LPCA
    max_seconds: float = 5.0  # per solve (every start); time_limited says when it cut
    #: LM iterations per start, every method: enough for IK to converge (the honest
    #: photo case's IK needs up to a few hundred; "converged" in the details says so)
    max_iterations: int = 1000
    starts: int = 3  # cold starts refined (SolveOptions.candidates; the interactive default)
    honest: HonestConfig = field(default_factory=HonestConfig)
    #: the honest case's scene priors (core.solve.options.UprightPrior / GroundPrior; off by
    #: default: they did not help on the validation subjects, docs/evaluation.md)
    upright: object | None = None
    ground: object | None = None
    #: the honest case's thorough search (posetrace solve's): cold starts refined
    thorough_starts: int = 10
    #: also the mismatch case (``"photo_mismatch"``, :mod:`core.evaluation.mismatch`)
    mismatch: bool = True
    #: SolveOptions fields set in every solve of the photo cases (a measured variant:
    #: e.g. :data:`FIXED_SEARCH_SIGMA`, the search's sigmas before issue 28)
    solver: dict = field(default_factory=dict)
    mismatch_model: MismatchConfig = field(default_factory=MismatchConfig)
    validation: bool = False  # evaluate on VALIDATION_SUBJECTS (see the module doc)
    #: fit the MFA on the training poses and their left/right mirror images (a
    #: measured variant, docs/evaluation.md; the shipped prior is used unless it is refitted)
    mirror_training: bool = False
    #: "subjects": held-out subjects (the real test); "frames": 5% random frames of all
    #: subjects held out, neighbours of every test frame in training (a diagnostic of
    #: how much the subject split costs; the paper's cross-validation did not say)
    split: str = "subjects"
    log: Callable[[str], None] | None = None


@dataclass
class MethodStats:
    errors_cm: list[float] = field(default_factory=list)
    times_ms: list[float] = field(default_factory=list)
    violations: int = 0
    time_limited: int = 0  # solves the time cap cut short (a loaded machine)
    converged: int = 0  # solves that stopped converged (not at the iteration cap)
    reproj_px: list[float] = field(default_factory=list)
    per_joint_cm: list[np.ndarray] = field(default_factory=list)

    def summary(self) -> dict:
        e = np.array(self.errors_cm)
        out = {
            "mean_cm": round(float(e.mean()), 3),
            "median_cm": round(float(np.median(e)), 3),
            "median_ms": round(float(np.median(self.times_ms)), 2),
            "limit_violations": round(self.violations / max(1, len(e)), 4),
            "time_limited": round(self.time_limited / max(1, len(e)), 4),
            "converged": round(self.converged / max(1, len(e)), 4),
            "n": int(len(e)),
        }
        if self.reproj_px:
            out["reprojection_px"] = round(float(np.mean(self.reproj_px)), 3)
        if self.per_joint_cm:
            out["per_joint_cm"] = [round(float(v), 2) for v in np.mean(self.per_joint_cm, 0)]
        return out


def violates_limits(ch: Character, x: np.ndarray, tol: float = 1e-6) -> bool:
    q = x[6:]
    return bool(np.any(q < ch.lower - tol) or np.any(q > ch.upper + tol))


# --- priors ---------------------------------------------------------------------------


def _cache_file(kind: str, key: str) -> Path:
    return cache_dir() / "eval" / f"{kind}-{key}.npz"


def fit_priors(
    cfg: EvalConfig,
    ch: Character,
    db: PoseDatabase,
    train: np.ndarray,
    size: str,
    shipped_mfa=None,
) -> dict[str, object]:
    """The priors of every method for one database size (fitted once, cached)."""
    from core.prior import load_prior
    from core.prior.gmm import GMM
    from core.prior.lpca import LPCA
    from core.prior.mfa import MFA
    from core.prior.pca import PCA
    from core.prior.ppca import PPCA

    rng = np.random.default_rng(cfg.seed + 1)
    idx = (
        train
        if size == "full"
        else np.sort(rng.choice(train, min(5000, len(train)), replace=False))
    )
    Q = db.poses[idx]
    key = hashlib.sha256(Q.tobytes()).hexdigest()[:12]
    out: dict[str, object] = {"IK": None}

    def cached(kind: str, params: str, make):
        f = _cache_file(kind, f"{key}-{params}")
        if f.is_file():
            try:
                return load_prior(f)
            except Exception:  # noqa: BLE001 - a broken cache entry is refitted
                pass
        t0 = time.perf_counter()
        m = make()
        f.parent.mkdir(parents=True, exist_ok=True)
        m.save(f)
        if cfg.log:
            cfg.log(
                f"  fitted {kind} ({params}) on {len(Q)} poses in {time.perf_counter() - t0:.1f} s"
            )
        return m

    m = cfg.methods
    if "PCA" in m:
        out["PCA"] = cached("pca", "95", lambda: PCA(n_components=0.95).fit(Q))
    if "PPCA" in m:
        out["PPCA"] = cached("ppca", "95", lambda: PPCA(n_components=0.95).fit(Q))
    if "GMM" in m:
        k, it, cap = cfg.gmm_components, cfg.gmm_iterations, cfg.gmm_max_poses
        Qg = Q
        if cap is not None and len(Q) > cap:
            Qg = Q[np.sort(np.random.default_rng(cfg.seed + 3).choice(len(Q), cap, replace=False))]
        out["GMM"] = cached(
            "gmm",
            f"k{k}i{it}n{len(Qg)}",
            lambda: GMM(n_components=k, max_iter=it, random_state=0).fit(Qg),
        )
    if "MFA" in m:
        if (
            size == "full"
            and shipped_mfa is not None
            and cfg.split == "subjects"
            and not cfg.validation
            and not cfg.mirror_training
        ):
            out["MFA"] = shipped_mfa
        else:
            from core.prior.features import layout_for, pose_features

            layout = layout_for(ch, shipped_mfa.n_features_in_) if shipped_mfa else "q"
            k = getattr(shipped_mfa, "n_components", cfg.mfa_components)
            d = getattr(shipped_mfa, "n_factors", cfg.mfa_factors)
            shared = getattr(shipped_mfa, "shared_psi", True)

            def features() -> np.ndarray:
                X = db.pose_vectors[idx]
                if cfg.mirror_training:
                    from core.body.mirror import mirror_poses

                    X = np.concatenate([X, mirror_poses(ch, X)])
                return pose_features(X, layout)

            out["MFA"] = cached(
                "mfa",
                f"k{k}d{d}{layout}{'s' if shared else 'c'}{'m' if cfg.mirror_training else ''}",
                lambda: MFA(n_components=k, n_factors=d, shared_psi=shared, random_state=0).fit(
                    features()
                ),
            )
    if "LPCA" in m:
        out["LPCA"] = LPCA(n_neighbors=cfg.lpca_neighbors).fit(db.pose_vectors[idx], ch)
    return out


# --- the two protocols -------------------------------------------------------------------


def _start_poses(cfg: EvalConfig, ch: Character, mfa) -> list[np.ndarray]:
    if cfg.start == "rest" or mfa is None:
        from core.retarget.retarget import tpose

        return [tpose(ch)]
    D = ch.n_coords
    return [np.concatenate([np.zeros(6), m[:D]]) for m in mfa.means_]


#: The search's sigmas before issue 28 (``posetrace eval --search-sigma fixed``): every
#: click searched at 4 px at least, each minimum refined at the clicks' own sigmas and
#: ranked there (docs/evaluation.md, "The search at the person's misfit").
FIXED_SEARCH_SIGMA: dict = {
    "search_sigma_share": None,
    "search_sigma_misfit": None,
    "search_answer": "refine",
}


def thorough_options(cfg: EvalConfig) -> SolveOptions:
    """``posetrace solve``'s search (its own options: 10 cold starts, the solver's
    iteration cap), as the user gets it; the eval's time cap."""
    return SolveOptions(
        max_seconds=max(cfg.max_seconds, 10.0), candidates=cfg.thorough_starts, **cfg.solver
    )


def _options(cfg: EvalConfig, starts: int | None = None) -> SolveOptions:
    n = cfg.starts if starts is None else starts
    return SolveOptions(
        **cfg.solver,
        max_seconds=cfg.max_seconds,
        max_iterations=cfg.max_iterations,
        candidates=n,
        align_candidates=max(SolveOptions().align_candidates, n),
    )


def _scene(cfg: EvalConfig, options: SolveOptions) -> SolveOptions:
    """``options`` with the honest case's scene priors (``cfg.upright``, ``cfg.ground``)."""
    return replace(options, upright=cfg.upright, ground=cfg.ground)


def table1(cfg: EvalConfig, ch: Character, X: np.ndarray, priors: dict, starts) -> dict:
    pts = K.compile_points(ch, list(TABLE1_POINTS))
    stats = {m: MethodStats() for m in priors}
    opts = _options(cfg)
    for name, prior in priors.items():
        solver = Solver(ch, prior, opts)
        for x in X:
            cs = ConstraintSet(ch, prior_weight=cfg.prior_weight)
            for n, t in zip(TABLE1_POINTS, K.point_positions(ch, x, pts), strict=True):
                cs.add(Point3D(point=n, target=t, sigma=cfg.sigma3d))
            t0 = time.perf_counter()
            r = solver.solve(cs, starts=starts)
            stats[name].times_ms.append((time.perf_counter() - t0) * 1e3)
            err = np.linalg.norm(K.joint_positions(ch, r.x) - K.joint_positions(ch, x), axis=1)
            stats[name].errors_cm.append(100 * float(err.mean()))
            stats[name].per_joint_cm.append(100 * err)
            stats[name].violations += violates_limits(ch, r.x)
            stats[name].time_limited += r.time_limited
            stats[name].converged += r.converged
    return {m: s.summary() for m, s in stats.items()}


def nearest_training_pose_cm(
    ch: Character, train_poses: np.ndarray, test_poses: np.ndarray, chunk: int = 50_000
) -> np.ndarray:
    """For each test pose, the mean joint distance (cm) to the nearest training pose
    (nearest in summed squared joint distance),
    both compared in the pelvis frame (root translation and orientation removed): how
    novel the test poses are, which bounds what a prior that memorises can reach."""
    from scipy.spatial import cKDTree

    def feats(Q: np.ndarray) -> np.ndarray:
        X = np.zeros((len(Q), ch.n_pose))
        X[:, 6:] = Q
        return K.forward_batch(ch, X).reshape(len(Q), -1)

    T = feats(np.asarray(test_poses, dtype=float))
    best_l2 = np.full(len(T), np.inf)
    best = np.full(len(T), np.inf)
    for i in range(0, len(train_poses), chunk):  # bounded memory
        F = feats(np.asarray(train_poses[i : i + chunk], dtype=float))
        l2, j = cKDTree(F).query(T, k=1)
        d = np.linalg.norm((F[j] - T).reshape(len(T), -1, 3), axis=2).mean(1)
        better = l2 < best_l2
        best_l2[better], best[better] = l2[better], d[better]
    return 100 * best


def random_camera(rng: np.random.Generator, x: np.ndarray, ch: Character) -> PinholeCamera:
    """A plausible photo camera: 3-6 m away, around the person, eye height +-, a
    640x480..1280x960 image with focal = image diagonal (the app's default)."""
    w = int(rng.choice([640, 800, 1024, 1280]))
    h = w * 3 // 4
    P = K.joint_positions(ch, x)
    target = P.mean(0)
    az = rng.uniform(0, 2 * np.pi)
    el = np.deg2rad(rng.uniform(-10, 30))
    dist = rng.uniform(3.0, 6.0)
    eye = target + dist * np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
    R, t = look_at(eye, target)
    f = float(np.hypot(w, h))
    return PinholeCamera(width=w, height=h, fx=f, R=R, t=t)


def _photo_cameras(cfg: EvalConfig, ch: Character, X: np.ndarray) -> list[PinholeCamera]:
    rng = np.random.default_rng(cfg.seed + 7)
    return [random_camera(rng, x, ch) for x in X]


def _photo_clicks(cfg: EvalConfig, ch: Character, x: np.ndarray, cam, pts) -> ConstraintSet:
    cs = ConstraintSet(ch, cameras={"photo": cam}, prior_weight=cfg.prior_weight)
    y = cam.project(K.point_positions(ch, x, pts))
    for n, t in zip(MOCAP_PHOTO_POINTS, y, strict=True):
        cs.add(Point2D(point=n, target=t, camera="photo", sigma=cfg.sigma2d))
    return cs


def photo_hypotheses(
    cfg: EvalConfig, ch: Character, X: np.ndarray, prior, starts, n: int = 3
) -> dict:
    """The photo case with ``solve(..., hypotheses=n)``: how much closer the best of the
    n depth hypotheses is than the first (what a user cycling through them gains), and
    how often the first is already the best; the first is the consensus of the minima,
    ``"lowest_energy_mean_cm"`` the lowest-energy minimum."""
    pts = K.compile_points(ch, list(MOCAP_PHOTO_POINTS))
    solver = Solver(ch, prior, _options(cfg))
    first, lowest, best, got, first_best, times = [], [], [], [], 0, []
    for x, cam in zip(X, _photo_cameras(cfg, ch, X), strict=True):
        cs = _photo_clicks(cfg, ch, x, cam, pts)
        t0 = time.perf_counter()
        r = solver.solve(cs, starts=starts, hypotheses=n)
        times.append((time.perf_counter() - t0) * 1e3)
        hyps = r.hypotheses or [r]
        P = K.joint_positions(ch, x)
        e = [100 * pa_mpjpe(K.joint_positions(ch, h.x), P) for h in hyps]
        first.append(e[0])
        low = hyps[0].lowest  # the lowest-energy minimum behind a consensus answer
        lowest.append(100 * pa_mpjpe(K.joint_positions(ch, low.x), P))
        best.append(min(e))
        got.append(len(hyps))
        first_best += int(np.argmin(e) == 0)
    return {
        "n": n,
        "first_mean_cm": round(float(np.mean(first)), 3),
        "lowest_energy_mean_cm": round(float(np.mean(lowest)), 3),
        "best_of_n_mean_cm": round(float(np.mean(best)), 3),
        "best_of_n_median_cm": round(float(np.median(best)), 3),
        "first_is_best": round(first_best / len(X), 4),
        "mean_hypotheses_found": round(float(np.mean(got)), 2),
        "median_ms": round(float(np.median(times)), 1),
    }


def photo_case(cfg: EvalConfig, ch: Character, X: np.ndarray, priors: dict, starts) -> dict:
    """The ideal photo case (``"photo_ideal"``): exact clicks of the model's own
    motion-capture points in the true camera (see the module doc)."""
    pts = K.compile_points(ch, list(MOCAP_PHOTO_POINTS))
    stats = {m: MethodStats() for m in priors}
    cams = _photo_cameras(cfg, ch, X)
    opts = _options(cfg)
    for name, prior in priors.items():
        solver = Solver(ch, prior, opts)
        for x, cam in zip(X, cams, strict=True):
            cs = _photo_clicks(cfg, ch, x, cam, pts)
            y = cam.project(K.point_positions(ch, x, pts))
            t0 = time.perf_counter()
            r = solver.solve(cs, starts=starts)
            stats[name].times_ms.append((time.perf_counter() - t0) * 1e3)
            P_sol = K.point_positions(ch, r.x, pts)
            stats[name].errors_cm.append(
                100 * pa_mpjpe(K.joint_positions(ch, r.x), K.joint_positions(ch, x))
            )
            stats[name].reproj_px.append(
                float(np.linalg.norm(cam.project(P_sol) - y, axis=1).mean())
            )
            stats[name].violations += violates_limits(ch, r.x)
            stats[name].time_limited += r.time_limited
            stats[name].converged += r.converged
    return {m: s.summary() for m, s in stats.items()}


def split_poses(cfg: EvalConfig, db: PoseDatabase) -> tuple[np.ndarray, np.ndarray]:
    """Training and evaluated poses: held-out test subjects (the default), the
    validation subjects (trained without them and without the test subjects), or 5%
    random frames (a diagnostic)."""
    if cfg.split == "frames":
        rng0 = np.random.default_rng(cfg.seed + 11)
        perm = rng0.permutation(len(db))
        n_te = len(db) // 20
        return np.sort(perm[n_te:]), np.sort(perm[:n_te])
    if cfg.validation:
        held = np.isin(db.subjects, list(VALIDATION_SUBJECTS))
        test_subj = np.isin(db.subjects, list(TEST_SUBJECTS))
        return np.flatnonzero(~held & ~test_subj), np.flatnonzero(held)
    return train_test_split(db)


def honest_poses(
    cfg: EvalConfig,
    db: PoseDatabase,
    test: np.ndarray,
    skeletons: dict,
    pool: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The honest case's test poses: from the evaluated subjects with a skeleton of
    their own (``cfg.n_test`` of them), and each one's subject. ``pool``: (poses,
    subjects) of an external test set instead of ``db``'s ``test`` poses, drawn the
    same way (a set in the held-out poses' order draws the same poses)."""
    poses, subjects = (db.pose_vectors[test], db.subjects[test]) if pool is None else pool
    idx = np.flatnonzero(np.isin(subjects, sorted(skeletons)))
    if len(idx) == 0:
        return np.zeros((0, poses.shape[1])), np.zeros(0, dtype=str)
    rng = np.random.default_rng(cfg.seed + 31)
    idx = np.sort(rng.choice(idx, min(cfg.n_test, len(idx)), replace=False))
    return np.asarray(poses[idx], dtype=float), np.asarray(subjects)[idx]


def photo_cases(
    cfg: EvalConfig,
    ch: Character,
    db: PoseDatabase,
    test: np.ndarray,
    skeletons: dict,
    kind: str = "honest",
    pool: tuple[np.ndarray, np.ndarray] | None = None,
) -> list:
    """The cases of the honest photo case (``kind`` "honest", :mod:`core.evaluation.photo`)
    or of the mismatch case ("mismatch", :mod:`core.evaluation.mismatch`: the same poses
    of a person who is not the character). ``pool``: see :func:`honest_poses`."""
    from core.evaluation import photo as EP

    Xh, subj = honest_poses(cfg, db, test, skeletons, pool)
    if len(Xh) == 0:
        return []
    if kind == "mismatch":
        from core.evaluation import mismatch as MM

        return MM.make_cases(ch, Xh, subj, skeletons, cfg.seed, cfg.honest, cfg.mismatch_model)
    return EP.make_cases(ch, Xh, subj, skeletons, cfg.seed, cfg.honest)


def honest_photo(
    cfg: EvalConfig,
    ch: Character,
    db: PoseDatabase,
    test: np.ndarray,
    skeletons: dict,
    priors: dict,
    starts,
    pool: tuple[np.ndarray, np.ndarray] | None = None,
    kind: str = "honest",
) -> dict:
    """The honest photo case (:mod:`core.evaluation.photo`): every method, the floor, and the
    thorough search's hypotheses with MFA. Keys as in :func:`run`'s result. ``pool``:
    see :func:`honest_poses`. ``kind`` "mismatch": the same of the mismatch case, every
    key ``photo_...`` as ``photo_mismatch_...``."""
    from core.evaluation import photo as EP
    from core.evaluation.diagnose import true_pose

    cases = photo_cases(cfg, ch, db, test, skeletons, kind, pool)
    if not cases:
        return {}
    subj = np.array([c.subject for c in cases])
    if cfg.log:
        cfg.log(f"{kind} photo case on {len(cases)} poses of subjects {sorted(set(subj))}")
    res = EP.run_methods(
        ch, cases, priors, starts, _scene(cfg, _options(cfg)), cfg.honest, cfg.prior_weight,
        cfg.log,
    )  # fmt: skip
    out: dict = {"photo": {m: v["mean_cm"] for m, v in res.items()}, "photo_details": res}
    if cfg.honest.fit_proportions:
        fl = EP.floors(ch, cases, fit=True)
    else:
        tp = true_pose(ch, cases, cfg.honest)
        fl = {"mean_cm": tp["floor_cm"], "median_cm": tp["floor_median_cm"]}
        out["photo_true_pose"] = tp
    out["photo_floor_cm"] = fl["mean_cm"]
    out["photo_floor"] = fl
    if "MFA" in priors and cfg.photo_hypotheses > 1:
        if cfg.log:
            cfg.log(f"{kind} photo case, MFA thorough search ({cfg.thorough_starts} starts)")
        solve_cfg = replace(cfg.honest, fit_proportions=cfg.honest.solve_fit_proportions)
        out["photo_hypotheses"] = EP.run_hypotheses(
            ch,
            cases,
            priors["MFA"],
            _scene(cfg, thorough_options(cfg)),
            cfg.photo_hypotheses,
            solve_cfg,
            cfg.prior_weight,
        )
        if solve_cfg.fit_proportions != cfg.honest.fit_proportions:  # its own floor
            out["photo_hypotheses"]["floor_cm"] = EP.floors(
                ch, cases, fit=solve_cfg.fit_proportions
            )["mean_cm"]
        out["photo_hypotheses"]["fit_proportions"] = solve_cfg.fit_proportions
    if "MFA" in res and "IK" in res and res["IK"]["mean_cm"] > 0:
        out["photo_mfa_ik_ratio"] = round(res["MFA"]["mean_cm"] / res["IK"]["mean_cm"], 3)
    if cfg.photo_hypotheses > 1:
        # every method with the same starts and the depth flips: the answer is the
        # consensus of its minima (as the window's background search gives it)
        if cfg.log:
            cfg.log("honest photo case, every method with the depth flips")
        found = EP.run_methods(
            ch, cases, priors, starts, _scene(cfg, _options(cfg)), cfg.honest,
            cfg.prior_weight, cfg.log, hypotheses=cfg.photo_hypotheses,
        )  # fmt: skip
        out["photo_depth_search"] = {
            m: {"first_cm": v["mean_cm"], "lowest_energy_cm": v["lowest_energy_cm"]}
            for m, v in found.items()
        }
        out["photo_depth_search_details"] = found
        if "MFA" in found and "IK" in found and found["IK"]["mean_cm"] > 0:
            out["photo_depth_search_mfa_ik_ratio"] = {
                k: round(found["MFA"][k] / found["IK"][k], 3)
                for k in ("mean_cm", "lowest_energy_cm")
            }
    out["photo_config"] = {
        "n_test": len(cases),
        "subjects": sorted(set(subj.tolist())),
        "swapped_pairs": sum(len(c.swapped) for c in cases),
        **{k: v for k, v in cfg.honest.__dict__.items()},
        "upright": cfg.upright is not None,
        "ground": cfg.ground is not None,
        "solver": dict(cfg.solver),
    }
    if kind == "mismatch":
        out["photo_config"]["mismatch"] = {
            k: (dict(v) if isinstance(v, dict) else v)
            for k, v in cfg.mismatch_model.__dict__.items()
        }
        out = {k.replace("photo", "photo_mismatch", 1): v for k, v in out.items()}
    return out


def run(
    cfg: EvalConfig,
    ch: Character,
    db: PoseDatabase,
    shipped_mfa=None,
    skeletons: dict[str, Character] | None = None,
    test_poses=None,
    test_subjects=None,
) -> dict:
    """Table 1, the ideal and the honest photo case for every method and database size.
    ``skeletons``: subject -> that subject's own skeleton (:mod:`core.data.subjects`); the
    honest case needs them (without, only the ideal case runs). ``test_poses`` (N, 6+D):
    an external test set (``--test-data``, :mod:`core.evaluation.foreign`) instead of the
    database's held-out subjects; the priors still train on the training subjects.
    Its poses are drawn as the held-out ones are (by position), so a set in the
    held-out poses' order (``data write-foreign --poses``) is evaluated pose for pose
    against them. ``test_subjects`` (N,): its poses' subjects; the honest case runs on
    the poses whose subject has a skeleton in ``skeletons`` (none without them)."""
    train, test = split_poses(cfg, db)
    rng = np.random.default_rng(cfg.seed)
    X = db.pose_vectors[np.sort(rng.choice(test, min(cfg.n_test, len(test)), replace=False))]
    pool = None
    if test_poses is not None:  # an external test set: any of its poses, same draw
        n = min(cfg.n_test, len(test_poses))
        pick = np.sort(np.random.default_rng(cfg.seed).choice(len(test_poses), n, replace=False))
        X = np.asarray(test_poses, dtype=float)[pick]
        if test_subjects is None:
            skeletons = None
        else:
            pool = (np.asarray(test_poses, dtype=float), np.asarray(test_subjects, dtype=str))
    t0 = time.perf_counter()
    out: dict = {
        "table1": {},
        "photo": {},
        "photo_ideal": {},
        "details": {"table1": {}, "photo_ideal": {}},
    }
    for size in cfg.sizes:
        if cfg.log:
            cfg.log(f"database {size}: fitting priors")
        priors = fit_priors(cfg, ch, db, train, size, shipped_mfa)
        starts = _start_poses(
            cfg, ch, priors.get("MFA") if size == "full" else (shipped_mfa or priors.get("MFA"))
        )
        if cfg.log:
            cfg.log(f"database {size}: Table 1 protocol on {len(X)} test poses")
        t1 = table1(cfg, ch, X, priors, starts)
        out["table1"][size] = {m: v["mean_cm"] for m, v in t1.items()}
        out["details"]["table1"][size] = t1
        if cfg.photo and size == "full":
            if cfg.log:
                cfg.log("ideal photo case (full database)")
            ph = photo_case(cfg, ch, X, priors, starts)
            out["photo_ideal"] = {m: v["mean_cm"] for m, v in ph.items()}
            out["details"]["photo_ideal"] = ph
            if "MFA" in priors and cfg.photo_hypotheses > 1:
                if cfg.log:
                    cfg.log(f"ideal photo case, MFA with {cfg.photo_hypotheses} hypotheses")
                out["photo_ideal_hypotheses"] = {
                    "MFA": photo_hypotheses(cfg, ch, X, priors["MFA"], starts, cfg.photo_hypotheses)
                }
            if skeletons:
                hon = honest_photo(cfg, ch, db, test, skeletons, priors, starts, pool)
                out["details"]["photo"] = hon.pop("photo_details", {})
                out["details"]["photo_depth_search"] = hon.pop("photo_depth_search_details", {})
                out.update(hon)
                if cfg.mismatch:
                    mis = honest_photo(
                        cfg, ch, db, test, skeletons, priors, starts, pool, kind="mismatch"
                    )
                    out["details"]["photo_mismatch"] = mis.pop("photo_mismatch_details", {})
                    out["details"]["photo_mismatch_depth_search"] = mis.pop(
                        "photo_mismatch_depth_search_details", {}
                    )
                    out.update(mis)
    nn = nearest_training_pose_cm(ch, db.poses[train], X[:, 6:])
    out["nearest_training_pose_cm"] = {
        "mean": round(float(nn.mean()), 3),
        "median": round(float(np.median(nn)), 3),
    }
    full = out["table1"].get("full", {})
    if "MFA" in full and "IK" in full and full["IK"] > 0:
        out["mfa_ik_ratio_full"] = round(full["MFA"] / full["IK"], 3)
    out["config"] = {
        "n_test": len(X),
        "test_subjects": sorted(set(db.subjects[test].tolist()))
        if cfg.split == "subjects" and test_poses is None
        else "5% random frames of every subject"
        if test_poses is None
        else "none: an external test set (--test-data)",
        "validation": cfg.validation,
        "train_poses": int(len(train)),
        "fps": db.fps,
        "sigma3d_m": cfg.sigma3d,
        "sigma2d_px": cfg.sigma2d,
        "prior_weight": cfg.prior_weight,
        "start": cfg.start,
        "starts_refined": cfg.starts,
        "photo_hypotheses": cfg.photo_hypotheses,
        "max_iterations": cfg.max_iterations,
        "max_seconds": cfg.max_seconds,
        "split": cfg.split,
        "seed": cfg.seed,
        "solver": dict(cfg.solver),
        "joints": [j.name for j in ch.joints],
    }
    if test_poses is not None:
        out["config"]["honest_photo"] = (
            "the test poses' subjects' own ASF skeletons"
            if out.get("photo")
            else "none: no ASF skeleton of the test set's subjects"
        )
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def run_diagnose(
    cfg: EvalConfig,
    ch: Character,
    db: PoseDatabase,
    shipped_mfa,
    skeletons: dict[str, Character],
    kinds: tuple[str, ...] = ("honest", "mismatch"),
) -> dict:
    """``posetrace eval --diagnose`` (:mod:`core.evaluation.diagnose`): per photo case
    (``"photo"``, the honest one; ``"photo_mismatch"``), every pose's truth, warm-from-truth
    minimum and chosen minimum under ``posetrace solve``'s thorough search (MFA, the
    honest case's click settings, Fit proportions as the search has it)."""
    from core.errors import DatasetError
    from core.evaluation.diagnose import diagnose

    if not skeletons:
        raise DatasetError("--diagnose needs the subjects' ASF skeletons (--asf)")
    train, test = split_poses(cfg, db)
    mfa = fit_priors(replace(cfg, methods=("MFA",)), ch, db, train, "full", shipped_mfa)["MFA"]
    solve_cfg = replace(cfg.honest, fit_proportions=cfg.honest.solve_fit_proportions)
    out: dict = {}
    for kind in kinds:
        cases = photo_cases(cfg, ch, db, test, skeletons, kind)
        if cfg.log:
            cfg.log(f"diagnosing the {kind} photo case on {len(cases)} poses")
        key = "photo" if kind == "honest" else f"photo_{kind}"
        out[key] = diagnose(
            ch, cases, mfa, _scene(cfg, thorough_options(cfg)), max(2, cfg.photo_hypotheses),
            solve_cfg, cfg.prior_weight, cfg.log,
        )  # fmt: skip
    out["config"] = {
        "n_test": cfg.n_test,
        "validation": cfg.validation,
        "seed": cfg.seed,
        "search": f"posetrace solve's: {cfg.thorough_starts} cold starts, depth flips, "
        f"{max(2, cfg.photo_hypotheses)} hypotheses, Fit proportions "
        f"{'on' if solve_cfg.fit_proportions else 'off'}",
        "click_sigma_px": cfg.honest.sigma_px,
        "click_loss": cfg.honest.loss,
        "solver": dict(cfg.solver),
    }
    return out


def markdown(res: dict) -> str:
    """Table 1 and the ideal photo case (one row per method), then the honest photo
    case beside the ideal one with the floor."""
    lines = [
        "| method | 5k mean cm | full mean cm | full median cm | full ms | full converged "
        "| ideal photo PA-MPJPE cm | ideal photo median cm | ideal photo ms | ideal reproj px |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    d = res["details"]

    def g(dct, k):
        v = dct.get(k)
        return "" if v is None else f"{v}"

    for m in METHODS:
        if m not in res["table1"].get("full", {}) and m not in res["table1"].get("5k", {}):
            continue
        f = d["table1"].get("full", {}).get(m, {})
        s5 = d["table1"].get("5k", {}).get(m, {})
        ph = d.get("photo_ideal", {}).get(m, {})
        lines.append(
            f"| {m} | {g(s5, 'mean_cm')} | {g(f, 'mean_cm')} | {g(f, 'median_cm')} | "
            f"{g(f, 'median_ms')} | {g(f, 'converged')} | {g(ph, 'mean_cm')} | "
            f"{g(ph, 'median_cm')} | {g(ph, 'median_ms')} | {g(ph, 'reprojection_px')} |"
        )
    honest = d.get("photo", {})
    if honest:
        floor = res.get("photo_floor_cm", "")
        lines += [
            "",
            "| method | photo PA-MPJPE cm (honest) | median cm | floor cm | converged "
            "| iterations median (max) | ms | photo_ideal cm |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m in METHODS:
            h = honest.get(m)
            if not h:
                continue
            lines.append(
                f"| {m} | {h['mean_cm']} | {h['median_cm']} | {floor} | {h['converged']} | "
                f"{h['iterations_median']} ({h['iterations_max']}) | {h['median_ms']} | "
                f"{g(res.get('photo_ideal', {}), m)} |"
            )
        for m, v in res.get("photo_depth_search", {}).items():
            lines.append(
                f"| {m}, the same starts + depth flips | first {v['first_cm']} (lowest energy "
                f"{v['lowest_energy_cm']}) | | {floor} | | | | |"
            )
        hy = res.get("photo_hypotheses")
        if hy:
            n = res.get("config", {}).get("photo_hypotheses", 3)
            best = next(
                (
                    v
                    for k, v in hy.items()
                    if k.startswith("best_of_") and k.endswith("_cm") and "median" not in k
                ),
                "",
            )
            fit = ", proportions fitted" if hy.get("fit_proportions") else ""
            lines.append(
                f"| MFA, thorough search ({hy['starts']} starts + flips{fit}) | first "
                f"{hy['first_cm']} (lowest energy {hy.get('lowest_energy_cm', '')}) / best of "
                f"{n} {best} | | {hy.get('floor_cm', floor)} | | | "
                f"{hy['median_ms']} | |"
            )
    lines += cases_side_by_side(res)
    return "\n".join(lines)


def cases_side_by_side(res: dict) -> list[str]:
    """The ideal, honest and mismatch photo cases in one table (markdown lines): MFA's
    3-start solve, ``posetrace solve``'s search (first, best of 3), the floor."""
    out = ["", "| photo case | MFA 3-start cm | search first cm | search best of 3 cm | floor cm |",
           "|---|---|---|---|---|"]  # fmt: skip
    ideal = res.get("photo_ideal_hypotheses", {}).get("MFA", {})
    rows = [
        ("ideal", res.get("photo_ideal", {}).get("MFA"), ideal.get("first_mean_cm"),
         ideal.get("best_of_n_mean_cm"), ""),
    ]  # fmt: skip
    for key, name in (("photo", "honest"), ("photo_mismatch", "mismatch")):
        hy = res.get(f"{key}_hypotheses", {})
        best = next((v for k, v in hy.items() if k.startswith("best_of_") and k.endswith("_cm")
                     and "median" not in k), "")  # fmt: skip
        rows.append(
            (name, res.get(key, {}).get("MFA"), hy.get("first_cm"), best,
             res.get(f"{key}_floor_cm", ""))
        )  # fmt: skip
    for name, *v in rows:
        if any(x not in (None, "") for x in v):
            out.append(f"| {name} | " + " | ".join("" if x is None else f"{x}" for x in v) + " |")
    return out


def dumps(res: dict) -> str:
    return json.dumps(res)


__all__ = ["EvalConfig", "run", "run_diagnose", "markdown", "pa_mpjpe", "mpjpe", "statistics"]
