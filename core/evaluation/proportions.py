"""``posetrace eval --proportions``: figures of other proportions, from their clicks.

Rendered truth with known answers: a child, a heroic figure and a chibi figurine (and
an adult), each in the same held-out test-subject poses (subjects never trained on),
seen by random plausible cameras. Every figure's proportions are drawn from its
preset's prior (a figurine is not exactly the preset either), its camera stands as
far away for its size as a photographer would for a person (3-6 m for an adult's
height, proportionally nearer a smaller figure), and the 14 photo joints are its
clicks (their true projections, sigma 1 px, the true camera: the ideal photo case of
``posetrace eval``).
:func:`cases` makes them; ``python -m app.render.sample_photo --proportions`` renders the same
cases as mannequin photos with sidecars.

Each case is solved three ways (cold, from the prior's component means, as the photo
case): ``fixed``: the standard adult (as before proportions existed); ``preset``: the
right preset's scales; ``fit``: the preset with Fit proportions. Reported per preset:
median reprojection (px), PA-MPJPE of the 31 joints in the figure's own proportions
(cm; also scaled to the adult's height, for comparing figures of other sizes), and the
segment-scale error (%) up to the overall size (:func:`core.body.proportions.scale_errors`)
over the segments the clicks see (:data:`SEEN`). ``reference``: the same poses and
cameras on the standard adult at standard proportions (what an adult gets).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.body import kinematics as K
from core.body.proportions import (
    PRESETS,
    Proportions,
    sample_proportions,
    scale_errors,
    scaled_character,
    standing_height,
)
from core.body.skeleton import PHOTO_JOINTS, Character
from core.data.dataset import PoseDatabase, train_test_split
from core.geometry.camera import PinholeCamera, look_at
from core.geometry.metrics import pa_mpjpe
from core.solve.constraints import ConstraintSet, Point2D
from core.solve.options import SolveOptions
from core.solve.solver import Solver

#: The presets evaluated, in report order.
EVAL_PRESETS: tuple[str, ...] = ("adult", "child", "heroic", "chibi")

#: Segments the 14 photo clicks measure: each is (part of) the distance between two
#: clicked joints. Hands and feet carry no click; the neck and the head share the
#: neck-to-head click distance (reported, not in the summary).
SEEN: tuple[str, ...] = ("torso", "pelvis", "shoulders", "upper_arm", "forearm", "thigh", "shin")

SIGMA_PX = 1.0


@dataclass
class Case:
    """One rendered-truth figure: its pose (root in the world), proportions, camera."""

    preset: str
    pose_index: int
    subject: str
    x: np.ndarray
    truth: Proportions
    camera: PinholeCamera

    def figure(self, ch: Character) -> Character:
        return scaled_character(ch, self.truth)

    def to_dict(self) -> dict:
        return {
            "preset": self.preset,
            "pose_index": self.pose_index,
            "subject": self.subject,
            "pose": [float(v) for v in self.x],
            "proportions": self.truth.to_dict(),
            "camera": self.camera.to_dict(),
        }


def figure_camera(rng: np.random.Generator, x: np.ndarray, fig: Character, std: Character):
    """A plausible photo camera for a figure: around it, from a little below to above,
    3-6 m away for an adult's height (proportionally nearer a smaller figure), a
    640x480..1280x960 image, focal = image diagonal (the app's default)."""
    w = int(rng.choice([640, 800, 1024, 1280]))
    h = w * 3 // 4
    target = K.joint_positions(fig, x).mean(0)
    az = rng.uniform(0, 2 * np.pi)
    el = np.deg2rad(rng.uniform(-10, 30))
    dist = rng.uniform(3.0, 6.0) * standing_height(fig) / standing_height(std)
    eye = target + dist * np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
    R, t = look_at(eye, target)
    return PinholeCamera(width=w, height=h, fx=float(np.hypot(w, h)), R=R, t=t)


def test_pose_indices(db: PoseDatabase, n: int, seed: int = 0) -> np.ndarray:
    """``n`` poses of the held-out test subjects (the same for every preset)."""
    _, test = train_test_split(db)
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(test, size=min(n, len(test)), replace=False))


def cases(db: PoseDatabase, ch: Character, preset: str, n: int, seed: int = 0) -> list[Case]:
    """The rendered-truth cases of a preset (deterministic in ``seed``): the same test
    poses for every preset, proportions drawn from the preset's prior, a camera each."""
    idx = test_pose_indices(db, n, seed)
    k = EVAL_PRESETS.index(preset) if preset in EVAL_PRESETS else len(EVAL_PRESETS)
    rng = np.random.default_rng([seed, 101, k])
    base = Proportions.from_preset(preset)
    out = []
    for i in idx:
        truth = sample_proportions(base, rng)
        fig = scaled_character(ch, truth)
        x = db.pose_vectors[int(i)].copy()
        x[[0, 2]] = 0.0
        x[1] *= fig.rest_height() / ch.rest_height()  # the feet stay near the floor
        cam = figure_camera(rng, x, fig, ch)
        out.append(Case(preset, int(i), str(db.subjects[int(i)]), x, truth, cam))
    return out


def clicks(case: Case, ch: Character) -> tuple[ConstraintSet, np.ndarray]:
    """The case's 14 clicks (true projections) as a constraint set, and the pixels."""
    fig = case.figure(ch)
    y = case.camera.project(
        K.point_positions(fig, case.x, K.compile_points(fig, list(PHOTO_JOINTS)))
    )
    cs = ConstraintSet(ch, {"photo": case.camera})
    for name, t in zip(PHOTO_JOINTS, y, strict=True):
        cs.add(Point2D(point=name, target=t, camera="photo", sigma=SIGMA_PX))
    return cs, y


@dataclass
class _Stats:
    reproj: list[float]
    pa: list[float]
    pa_adult: list[float]
    scale: list[float]  # every (case, seen segment) error
    by_segment: dict[str, list[float]]
    ms: list[float]

    @classmethod
    def new(cls) -> _Stats:
        return cls([], [], [], [], {}, [])

    def summary(self, with_scale: bool) -> dict:
        out = {
            "reproj_px": round(statistics.median(self.reproj), 3),
            "pa_mpjpe_cm": round(float(np.mean(self.pa)), 3),
            "pa_mpjpe_median_cm": round(statistics.median(self.pa), 3),
            "pa_mpjpe_adult_height_cm": round(float(np.mean(self.pa_adult)), 3),
            "median_ms": round(statistics.median(self.ms), 1),
        }
        if with_scale:
            out["scale_error_pct"] = round(statistics.median(self.scale), 2)
            out["scale_error_pct_by_segment"] = {
                s: round(statistics.median(v), 2) for s, v in self.by_segment.items()
            }
        return out


def _solve(solver: Solver, case: Case, ch: Character, p: Proportions | None, st: _Stats) -> None:
    cs, y = clicks(case, ch)
    if p is not None:
        cs.set_proportions(p)
    t0 = time.perf_counter()
    r = solver.solve(cs)
    st.ms.append(1e3 * (time.perf_counter() - t0))
    fig = r.character(ch)
    got = r.proportions or Proportions()
    P = K.point_positions(fig, r.x, K.compile_points(fig, list(PHOTO_JOINTS)))
    st.reproj.append(float(np.linalg.norm(case.camera.project(P) - y, axis=1).mean()))
    truth_fig = case.figure(ch)
    pa = 100 * pa_mpjpe(K.joint_positions(fig, r.x), K.joint_positions(truth_fig, case.x))
    st.pa.append(pa)
    st.pa_adult.append(pa * standing_height(ch) / standing_height(truth_fig))
    errs = scale_errors(got, case.truth, [*SEEN, "head", "neck"])
    st.scale += [errs[s] for s in SEEN]
    for s, v in errs.items():
        st.by_segment.setdefault(s, []).append(v)


def run_proportions_eval(
    ch: Character,
    db: PoseDatabase,
    prior,
    quick: bool = False,
    n_test: int | None = None,
    seed: int = 0,
    starts: int = 3,
    log: Callable[[str], None] | None = None,
) -> dict:
    """The ``"proportions"`` block (module docstring)."""
    n = n_test if n_test is not None else (6 if quick else 20)
    solver = Solver(ch, prior, SolveOptions(candidates=starts))
    t_all = time.perf_counter()
    block: dict = {}
    ref = _Stats.new()
    for preset in EVAL_PRESETS:
        cs_ = cases(db, ch, preset, n, seed)
        if preset == EVAL_PRESETS[0]:
            # what an adult gets: the same poses and cameras, standard proportions
            for c in cs_:
                std_case = Case(c.preset, c.pose_index, c.subject, c.x, Proportions(), c.camera)
                _solve(solver, std_case, ch, None, ref)
        stats = {m: _Stats.new() for m in ("fixed", "preset", "fit")}
        for c in cs_:
            _solve(solver, c, ch, None, stats["fixed"])
            if preset != "adult":
                _solve(solver, c, ch, Proportions.from_preset(preset, fit=False), stats["preset"])
            _solve(solver, c, ch, Proportions.from_preset(preset, fit=True), stats["fit"])
        if preset == "adult":  # the adult preset is the standard character
            stats["preset"] = stats["fixed"]
        block[preset] = {
            "fixed": stats["fixed"].summary(True),
            "preset": stats["preset"].summary(True),
            "fit": stats["fit"].summary(True),
            "heads_tall_preset": round(Proportions.from_preset(preset).heads_tall(ch), 2),
            "variety_log_sd": PRESETS[preset].variety,
        }
        if log:
            f = block[preset]["fit"]
            log(
                f"{preset}: fixed {block[preset]['fixed']['reproj_px']} px / "
                f"{block[preset]['fixed']['pa_mpjpe_cm']} cm, fit {f['reproj_px']} px / "
                f"{f['pa_mpjpe_cm']} cm, scale error {f['scale_error_pct']}%"
            )
    block["reference"] = {
        k: v for k, v in ref.summary(False).items() if k != "pa_mpjpe_adult_height_cm"
    }
    chibi = block["chibi"]["fit"]
    block["chibi_fit_over_adult_pa_mpjpe"] = round(
        chibi["pa_mpjpe_adult_height_cm"] / max(block["reference"]["pa_mpjpe_cm"], 1e-9), 3
    )
    block["n_per_preset"] = n
    block["seen_segments"] = list(SEEN)
    block["seconds"] = round(time.perf_counter() - t_all, 1)
    block["note"] = (
        "held-out test-subject poses; each figure's proportions drawn from its preset's "
        "prior; clicks = true projections of the 14 photo joints (sigma 1 px), true camera; "
        "cold solves (the prior's component means); scale error up to the overall size"
    )
    return {"proportions": block}
