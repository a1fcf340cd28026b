"""The honest photo case of ``posetrace eval``: a photo as a user has it.

``core.evaluation.evaluate``'s ideal photo case (``"photo_ideal"``) flatters the solver four ways:
the test pose is drawn on the model's own character, the clicks are exact projections
of the model's own body points, the solver is given the true camera, and IK stops at
an iteration cap. Here (``"photo"``), for each held-out test pose:

* **the subject's own skeleton**: the pose's joint coordinates on the subject's ASF
  skeleton (:mod:`core.data.subjects`), as the mocap recorded it; test poses come from the
  held-out subjects that have an ASF file (02, 17, 86, 131; subject 13 is a BVH
  conversion without one);
* **a photo camera**: random image size (landscape or portrait), focal length from a
  31 to 71 degree diagonal field of view, distance so the person fills 50-90% of the
  frame, all around the person, from 10 degrees below to 30 above, a little roll;
* **clicks where annotators put them**: the 14 points of LSP / MPII-style labels
  (:data:`core.body.skeleton.LABELLED_JOINTS`: the crown, the upper neck, annotator hips)
  on the subject's skeleton, projected, with Gaussian noise (3 px per axis) and each
  left/right pair swapped with probability 2%;
* **no camera**: the solver gets the default camera of the photo's size
  (:func:`core.annotate.posing.default_camera`, focal = image diagonal, level, in front), so
  neither the focal length nor the camera's orientation or place;
* **the app's clicks** (no sigma of their own: 2 px for the answer,
  :data:`core.solve.constraints.DEFAULT_SIGMA`, the search's for the search), and the
  figure as the user gets it: the standard adult in the window (``"photo"``), the adult
  with Fit proportions in ``posetrace solve``'s thorough search (``"photo_hypotheses"``).

Score: PA-MPJPE (cm) over 14 motion-capture points (head centre, upper neck, the joint
centres of shoulders, elbows, wrists, hips, knees, ankles:
:data:`core.body.skeleton.MOCAP_PHOTO_POINTS`) of the solved pose on the model's character
against the same points of the subject's skeleton. The **floor** is the best any pose
of the model's character can do: the character fitted straight to the subject's 14
points in 3D (similarity-aligned IK from the true pose, inside the joint limits).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LABELLED_JOINTS, MOCAP_PHOTO_POINTS, Character
from core.geometry.alignment import similarity_aligned
from core.geometry.camera import PinholeCamera, look_at
from core.solve.constraints import ConstraintSet, Point2D, Point3D
from core.solve.options import SolveOptions
from core.solve.solver import Solver

#: Left/right partners among the clicked points (index pairs into LABELLED_JOINTS).
LR_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (i, LABELLED_JOINTS.index(n.replace("left_", "right_")))
    for i, n in enumerate(LABELLED_JOINTS)
    if n.startswith("left_")
)


@dataclass(frozen=True)
class HonestConfig:
    click_noise_px: float = 3.0  # Gaussian, per axis
    swap_prob: float = 0.02  # per left/right pair
    #: the clicks' sigma (px) the solver is told; None: none, the product's default (the
    #: window's clicks: 2 px for the answer, the search's own for the search,
    #: core.solve.click_sigma)
    sigma_px: float | None = None
    loss: str = "l2"  # the clicks' loss (core.solve.constraints.LOSSES)
    loss_scale: float = 3.0  # in sigmas
    fov_deg: tuple[float, float] = (31.0, 71.0)  # diagonal field of view of the true camera
    fill: tuple[float, float] = (0.5, 0.9)  # person's extent / shorter image side
    elevation_deg: tuple[float, float] = (-10.0, 30.0)
    roll_sd_deg: float = 2.0
    portrait_prob: float = 0.5
    #: the solver's camera: "default" (the photo's default camera), or diagnostics:
    #: "true" (the true camera, as the ideal case), "focal" (default, true focal length)
    camera: str = "default"
    #: clicks at "labelled" (annotator) landmarks or at "mocap" points (a diagnostic)
    clicks: str = "labelled"
    #: fit the figure's proportions with the pose (core.body.proportions, adult preset and
    #: its prior); False: the standard character's bones (the window's default)
    fit_proportions: bool = False
    #: the same for the thorough search (``photo_hypotheses``): ``posetrace solve``'s
    #: default for a set of photo clicks that names no proportions
    solve_fit_proportions: bool = True


DEFAULT = HonestConfig()


@dataclass
class PhotoCase:
    """One synthetic photo of a held-out pose on its subject's skeleton."""

    subject: str
    x: np.ndarray  # the pose vector (the database's)
    truth: np.ndarray  # (14, 3) MOCAP_PHOTO_POINTS of the subject's skeleton
    true_camera: PinholeCamera
    camera: PinholeCamera  # what the solver gets
    clicks: np.ndarray  # (14, 2) pixels, LABELLED_JOINTS order (after noise and swaps)
    swapped: list[tuple[str, str]] = field(default_factory=list)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def photo_camera(
    rng: np.random.Generator, P: np.ndarray, cfg: HonestConfig = DEFAULT
) -> PinholeCamera:
    """A plausible photo of the body points ``P`` (N, 3): see the module doc."""
    w = int(rng.choice([640, 800, 1024, 1280]))
    h = w * 3 // 4
    if rng.random() < cfg.portrait_prob:
        w, h = h, w
    diag = math.hypot(w, h)
    fov = math.radians(rng.uniform(*cfg.fov_deg))
    f = 0.5 * diag / math.tan(0.5 * fov)
    lo, hi = P.min(0), P.max(0)
    centre = 0.5 * (lo + hi)
    extent = float(np.linalg.norm(hi - lo)) * 0.85 + 0.2  # roughly the figure's longest side
    dist = f * extent / (rng.uniform(*cfg.fill) * min(w, h))
    az = rng.uniform(0, 2 * np.pi)
    el = math.radians(rng.uniform(*cfg.elevation_deg))
    eye = centre + dist * np.array(
        [math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)]
    )
    # aimed up to 10% of the frame away from the person (who is then off centre)
    R0, _ = look_at(eye, centre)
    off = R0.T @ np.array([rng.uniform(-0.1, 0.1) * w / f, rng.uniform(-0.1, 0.1) * h / f, 0.0])
    R, _ = look_at(eye, centre + dist * off)
    roll = math.radians(rng.normal(0.0, cfg.roll_sd_deg))
    c, s = math.cos(roll), math.sin(roll)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R
    return PinholeCamera(width=w, height=h, fx=f, R=R, t=-R @ eye)


def make_cases(
    ch: Character,
    X: np.ndarray,
    subjects: Sequence[str],
    skeletons: dict[str, Character],
    seed: int = 0,
    cfg: HonestConfig = DEFAULT,
) -> list[PhotoCase]:
    """One :class:`PhotoCase` per pose (``subjects[i]`` has a skeleton in ``skeletons``)."""
    rng = np.random.default_rng(seed + 101)
    label = LABELLED_JOINTS if cfg.clicks == "labelled" else MOCAP_PHOTO_POINTS
    cases = []
    for x, s in zip(X, subjects, strict=True):
        sch = skeletons[s]
        truth = K.point_positions(sch, x, K.compile_points(sch, list(MOCAP_PHOTO_POINTS)))
        cam = photo_camera(rng, K.joint_positions(sch, x), cfg)
        y = cam.project(K.point_positions(sch, x, K.compile_points(sch, list(label))))
        y, swapped = annotated(rng, y, cfg)
        solver_cam = solver_camera(ch, cam, cfg)
        cases.append(PhotoCase(s, np.asarray(x, float), truth, cam, solver_cam, y, swapped))
    return cases


def annotated(
    rng: np.random.Generator, y: np.ndarray, cfg: HonestConfig
) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """Exact clicks ``y`` as an annotator gives them: ``cfg.click_noise_px`` of noise,
    and each left/right pair swapped with ``cfg.swap_prob``; with the pairs swapped."""
    y = y + rng.normal(scale=cfg.click_noise_px, size=y.shape)
    swapped = []
    for a, b in LR_PAIRS:
        if rng.random() < cfg.swap_prob:
            y[[a, b]] = y[[b, a]]
            swapped.append((LABELLED_JOINTS[a], LABELLED_JOINTS[b]))
    return y, swapped


def solver_camera(ch: Character, cam: PinholeCamera, cfg: HonestConfig) -> PinholeCamera:
    """The camera the solver is given for a photo taken by ``cam`` (``cfg.camera``: the
    true one, the photo's default camera, or that with the true focal length)."""
    from core.annotate.standing import default_camera

    solver_cam = cam if cfg.camera == "true" else default_camera(ch, cam.width, cam.height)
    return solver_cam.with_focal(cam.fx) if cfg.camera == "focal" else solver_cam


def clicks(
    ch: Character, case: PhotoCase, cfg: HonestConfig = DEFAULT, prior_weight: float = 1.0
) -> ConstraintSet:
    """The case's 14 clicks as a constraint set on the solver's camera."""
    cs = ConstraintSet(ch, cameras={"photo": case.camera}, prior_weight=prior_weight)
    if cfg.fit_proportions:
        from core.body.proportions import Proportions

        cs.set_proportions(Proportions.from_preset("adult", fit=True))
    names = LABELLED_JOINTS if cfg.clicks == "labelled" else MOCAP_PHOTO_POINTS
    sigma = cfg.sigma_px
    for n, t in zip(names, case.clicks, strict=True):
        cs.add(
            Point2D(
                point=n,
                target=t,
                camera="photo",
                sigma=sigma,
                loss=cfg.loss,
                loss_scale=cfg.loss_scale,
            )
        )
    return cs


def score_cm(ch: Character, x: np.ndarray, case: PhotoCase) -> float:
    """PA-MPJPE (cm) of pose ``x`` of ``ch`` against the case's truth (14 points)."""
    from core.geometry.metrics import pa_mpjpe

    P = K.point_positions(ch, x, K.compile_points(ch, list(MOCAP_PHOTO_POINTS)))
    return 100.0 * pa_mpjpe(P, case.truth)


def floor_cm(ch: Character, case: PhotoCase, rounds: int = 3, fit: bool = False) -> float:
    """The model's floor on this case: ``ch`` fitted to the subject's 14 points in 3D
    (the truth, similarity-aligned to the model's points, as 3D targets; IK from the
    true pose inside the joint limits; a few rounds of align-and-fit). ``fit``: the
    proportions fitted too (adult preset, its prior)."""
    return floor_fit(ch, case, rounds, fit)[2]


def floor_fit(
    ch: Character, case: PhotoCase, rounds: int = 3, fit: bool = False, prior=None
) -> tuple[np.ndarray, Character, float]:
    """:func:`floor_cm`'s pose, its figure (``ch`` unless ``fit``) and its error (cm):
    the character's best pose of the case's truth (in the truth's place, up to scale).
    ``prior``: the fit under that prior too (weight 1): the most natural pose of the
    truth, where the fit alone leaves the joints the 14 points do not hold (a twist, a
    foot) wherever its iterations took them."""
    solver = Solver(ch, prior, SolveOptions(max_iterations=300, max_seconds=5.0))
    x, body = case.x.copy(), ch
    for _ in range(rounds):
        pts = K.compile_points(body, list(MOCAP_PHOTO_POINTS))
        targets = similarity_aligned(case.truth, K.point_positions(body, x, pts))
        cs = ConstraintSet(ch)
        if fit:
            from core.body.proportions import proportions_of

            cs.set_proportions(proportions_of(body).with_fit(True))
        for n, t in zip(MOCAP_PHOTO_POINTS, targets, strict=True):
            cs.add(Point3D(point=n, target=t, sigma=0.01))
        r = solver.solve(cs, x0=x)
        x, body = r.x, r.character(ch)
    return x, body, score_cm(body, x, case)


# --- the protocol ------------------------------------------------------------------------


@dataclass
class _Stats:
    errors: list[float] = field(default_factory=list)
    ms: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    converged: int = 0
    time_limited: int = 0
    reproj: list[float] = field(default_factory=list)
    by_subject: dict[str, list[float]] = field(default_factory=dict)
    #: with several hypotheses: the lowest-energy minimum's errors (beside the answer's)
    lowest: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        e = np.asarray(self.errors)
        n = max(1, len(e))
        extra = {}
        if self.lowest:
            extra = {
                "lowest_energy_cm": round(float(np.mean(self.lowest)), 3),
                "lowest_energy_errors_cm": [round(float(v), 3) for v in self.lowest],
            }
        return {
            **extra,
            "mean_cm": round(float(e.mean()), 3),
            "median_cm": round(float(np.median(e)), 3),
            "median_ms": round(float(np.median(self.ms)), 2),
            "converged": round(self.converged / n, 4),
            "iterations_median": int(np.median(self.iterations)),
            "iterations_max": int(np.max(self.iterations)),
            "time_limited": round(self.time_limited / n, 4),
            "reprojection_px": round(float(np.mean(self.reproj)), 3),
            "by_subject_cm": {
                s: round(float(np.mean(v)), 3) for s, v in sorted(self.by_subject.items())
            },
            "errors_cm": [round(float(v), 3) for v in e],
            "n": int(len(e)),
        }


def _reproj_px(ch: Character, x: np.ndarray, case: PhotoCase, cfg: HonestConfig) -> float:
    names = LABELLED_JOINTS if cfg.clicks == "labelled" else MOCAP_PHOTO_POINTS
    y = case.camera.project(K.point_positions(ch, x, K.compile_points(ch, list(names))))
    return float(np.linalg.norm(y - case.clicks, axis=1).mean())


def run_methods(
    ch: Character,
    cases: Sequence[PhotoCase],
    priors: dict,
    starts,
    options: SolveOptions,
    cfg: HonestConfig = DEFAULT,
    prior_weight: float = 1.0,
    log: Callable[[str], None] | None = None,
    hypotheses: int = 1,
) -> dict:
    """Every method on every case (same starts, same optimiser): summaries by method.
    ``hypotheses`` > 1: the same starts with the depth flips, the first answer (the
    consensus of the minima) scored, and beside it the lowest-energy minimum."""
    out = {}
    for name, prior in priors.items():
        st = _Stats()
        solver = Solver(ch, prior, options)
        for case in cases:
            cs = clicks(ch, case, cfg, prior_weight)
            t0 = time.perf_counter()
            r = solver.solve(cs, starts=starts, hypotheses=hypotheses)
            st.ms.append((time.perf_counter() - t0) * 1e3)
            e = score_cm(r.character(ch), r.x, case)
            if hypotheses > 1:
                st.lowest.append(score_cm(r.lowest.character(ch), r.lowest.x, case))
            st.errors.append(e)
            st.by_subject.setdefault(case.subject, []).append(e)
            st.iterations.append(r.iterations)
            st.converged += int(r.converged)
            st.time_limited += int(r.time_limited)
            st.reproj.append(_reproj_px(r.character(ch), r.x, case, cfg))
        out[name] = st.summary()
        if log:
            log(f"  honest photo, {name}: {out[name]['mean_cm']} cm")
    return out


def run_hypotheses(
    ch: Character,
    cases: Sequence[PhotoCase],
    prior,
    options: SolveOptions,
    n: int = 3,
    cfg: HonestConfig = DEFAULT,
    prior_weight: float = 1.0,
) -> dict:
    """``solve(..., hypotheses=n)`` with the given options (``posetrace solve``'s thorough
    search: 10 cold starts and the depth flips): the first answer (the consensus of the
    minima), the lowest-energy minimum, the best of the n hypotheses, and the search
    time."""
    solver = Solver(ch, prior, options)
    first, minimum, best, ms, found, first_best, limited = [], [], [], [], [], 0, 0
    for case in cases:
        cs = clicks(ch, case, cfg, prior_weight)
        t0 = time.perf_counter()
        r = solver.solve(cs, hypotheses=n)
        ms.append((time.perf_counter() - t0) * 1e3)
        hyps = r.hypotheses or [r]
        e = [score_cm(h.character(ch), h.x, case) for h in hyps]
        first.append(e[0])
        low = hyps[0].lowest  # the lowest-energy minimum behind a consensus answer
        minimum.append(score_cm(low.character(ch), low.x, case))
        best.append(min(e))
        found.append(len(hyps))
        first_best += int(np.argmin(e) == 0)
        limited += int(r.time_limited)
    k = max(1, len(cases))
    return {
        "first_cm": round(float(np.mean(first)), 3),
        # the lowest-energy minimum (the first answer before the consensus,
        # SolveOptions.consensus_temperature)
        "lowest_energy_cm": round(float(np.mean(minimum)), 3),
        f"best_of_{n}_cm": round(float(np.mean(best)), 3),
        "first_median_cm": round(float(np.median(first)), 3),
        f"best_of_{n}_median_cm": round(float(np.median(best)), 3),
        "first_is_best": round(first_best / k, 4),
        "mean_hypotheses_found": round(float(np.mean(found)), 2),
        "median_ms": round(float(np.median(ms)), 1),
        "p90_ms": round(float(np.percentile(ms, 90)), 1),
        "time_limited": round(limited / k, 4),
        "first_errors_cm": [round(float(v), 3) for v in first],
        "lowest_energy_errors_cm": [round(float(v), 3) for v in minimum],
        "best_errors_cm": [round(float(v), 3) for v in best],
        "starts": options.candidates,
        "n": len(cases),
    }


def floors(ch: Character, cases: Sequence[PhotoCase], fit: bool = False) -> dict:
    f = [floor_cm(ch, c, fit=fit) for c in cases]
    return {"mean_cm": round(float(np.mean(f)), 3), "median_cm": round(float(np.median(f)), 3)}


__all__ = [
    "HonestConfig",
    "case_image",
    "case_png",
    "PhotoCase",
    "annotated",
    "clicks",
    "floor_cm",
    "floor_fit",
    "floors",
    "make_cases",
    "photo_camera",
    "run_hypotheses",
    "run_methods",
    "score_cm",
    "solver_camera",
]


# --- pictures ---------------------------------------------------------------------------


def case_png(
    path,
    ch: Character,
    case: PhotoCase,
    poses: Sequence[np.ndarray],
    labels: Sequence[str] | None = None,
    sketch: Character | None = None,
    cell: tuple[int, int] = (360, 420),
    figures: Sequence[Character] | None = None,
) -> None:
    """:func:`case_image` written as a PNG."""
    from core.photo.plot import write_png

    write_png(path, case_image(ch, case, poses, labels, sketch, cell, figures))


def case_image(
    ch: Character,
    case: PhotoCase,
    poses: Sequence[np.ndarray],
    labels: Sequence[str] | None = None,
    sketch: Character | None = None,
    cell: tuple[int, int] = (360, 420),
    figures: Sequence[Character] | None = None,
) -> np.ndarray:
    """One column per solved pose: top, the photo as the solver saw it (its camera, the
    clicks as green dots, the subject's true skeleton grey); bottom, the same from 90
    degrees to the side of the camera, the truth similarity-aligned onto the pose so
    that what the photo cannot show (depth, lean) shows. ``sketch``: the subject's
    skeleton (for the truth drawn in grey; default: none). ``figures``: each pose's
    own figure (fitted proportions; default ``ch``). Returns the BGR image."""
    import cv2

    from core.photo.plot import draw_ground, draw_pose, photo_crop, view_camera

    w, h = cell
    figs = list(figures) if figures is not None else [ch] * len(poses)
    grey = (175, 175, 175)
    canvas = np.full((2 * h, len(poses) * w, 3), 255, np.uint8)
    crop_cam, (s, off) = photo_crop(ch, poses, case.camera, case.clicks, w, h)
    # the truth drawn in the solver's camera: its projection in the true camera, as 2D
    true_uv = None
    if sketch is not None:
        true_uv = case.true_camera.project(K.joint_positions(sketch, case.x)) * s + off
    for i, (x, fig) in enumerate(zip(poses, figs, strict=True)):
        x = np.asarray(x, dtype=float)
        top = np.full((h, w, 3), 255, np.uint8)
        if true_uv is not None:
            for j, jt in enumerate(sketch.joints):
                if jt.parent >= 0:
                    a, b = true_uv[jt.parent], true_uv[j]
                    cv2.line(top, tuple(a.astype(int)), tuple(b.astype(int)), grey, 5, cv2.LINE_AA)
        draw_pose(top, fig, x, crop_cam)
        for u, v in case.clicks * s + off:
            cv2.circle(top, (int(u), int(v)), 4, (40, 170, 40), -1, cv2.LINE_AA)
        P = K.joint_positions(fig, x)
        fwd = case.camera.R[2]
        az = float(np.degrees(np.arctan2(fwd[0], fwd[2]))) + 270.0
        side = np.full((h, w, 3), 255, np.uint8)
        scam = view_camera(P, w, h, az, 5.0)
        draw_ground(side, scam, float(P[:, 1].min()), P.mean(0))
        if sketch is not None:
            T = similarity_aligned(K.joint_positions(sketch, case.x), P)
            uv = scam.project(T)
            for j, jt in enumerate(sketch.joints):
                if jt.parent >= 0:
                    a, b = uv[jt.parent], uv[j]
                    cv2.line(side, tuple(a.astype(int)), tuple(b.astype(int)), grey, 5, cv2.LINE_AA)
        draw_pose(side, fig, x, scam)
        if labels is not None:
            cv2.putText(
                top, str(labels[i]), (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                cv2.LINE_AA,
            )  # fmt: skip
        cv2.putText(
            side, "side view (truth grey)", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
            (90, 90, 90), 1, cv2.LINE_AA,
        )  # fmt: skip
        canvas[:h, i * w : (i + 1) * w] = top
        canvas[h:, i * w : (i + 1) * w] = side
        canvas[:, (i + 1) * w - 1] = 0
    return canvas
