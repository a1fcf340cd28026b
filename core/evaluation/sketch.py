"""``posetrace eval --sketch``: sketch a held-out pose's limbs and spine, solve, compare.

For each test pose (subjects the prior was not trained on, :func:`core.data.dataset.
train_test_split`) and a random plausible photo camera (:func:`core.evaluation.evaluate.
random_camera`), synthetic strokes are drawn over the projected ground truth the way a
hand draws them (:class:`StrokeNoise`): a rounded corner at the elbow / knee, overshoot
and sometimes a hook at the ends, low-frequency hand wobble (bones slightly curved),
sensor jitter of a few pixels, 30..3000 unevenly spaced samples, either drawing
direction.  Four limb sketches and one spine sketch per pose become constraints
(:mod:`core.solve.sketch`); the pose is solved with the prior (MFA) and with plain IK from the
same constraints and the same starts (the prior's component means), and compared with
the ground truth after a similarity alignment (PA-MPJPE, cm, all joints).

The strokes are oriented by a "current pose" as the application would have it: the
character in its neutral pose placed on the person (the true root translation and
orientation, every joint coordinate 0); the same pose is used to measure how often the
limb is inferred correctly from the stroke (:func:`core.solve.sketch.infer_limb`).  Stroke
recovery is reported separately: the detected elbow / knee against the true projection
(px) and each bone's detected 2D direction against the true projected bone (degrees).

Two constraint variants from the same strokes (:data:`VARIANTS`): ``"sketch"``, the
paper's (per limb one point and two orientations, four spine points), and
``"sketch_with_ends"``, which also pins each limb's root and tip joints to the stroke's
ends (``end_sigma_px``).  Orientation-only limbs leave the person's depth and torso tilt
free (a nearer, leaning person with foreshortened spine fits the same sketch); the ends
remove most of that (see ``docs/images/sketch_example.png``, made by :func:`example_from_database`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LIMBS, Character
from core.data.dataset import PoseDatabase, train_test_split
from core.errors import SketchError
from core.evaluation.evaluate import random_camera
from core.geometry.metrics import pa_mpjpe
from core.solve.constraints import ConstraintSet
from core.solve.options import SolveOptions
from core.solve.sketch import (
    DEFAULT_END_SIGMA_PX,
    DEFAULT_SIGMA_DIR,
    DEFAULT_SIGMA_PX,
    SPINE_JOINTS,
    add_limb_sketch,
    add_spine_sketch,
    get_sketch,
    infer_limb,
)
from core.solve.solver import Solver

# --- synthetic strokes ----------------------------------------------------------------------


@dataclass(frozen=True)
class StrokeNoise:
    """How a synthetic stroke departs from the ideal polyline (ranges are sampled
    uniformly per stroke; the sample count log-uniformly)."""

    jitter_px: tuple[float, float] = (0.5, 2.5)  # per-sample Gaussian sensor noise
    wobble_frac: float = 0.01  # low-frequency hand wobble, fraction of the stroke length
    overshoot_px: tuple[float, float] = (0.0, 10.0)  # past each end along its bone
    hook_prob: float = 0.3  # a small hook at an end (pen landing / lifting)
    hook_px: tuple[float, float] = (3.0, 10.0)
    corner_frac: float = 0.15  # rounded corner: tangent distance / shorter bone
    n_points: tuple[int, int] = (30, 3000)
    spine_overshoot_px: tuple[float, float] = (0.0, 4.0)  # spine ends are placed with care


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.array([1.0, 0.0])


def _dense(nodes: list[np.ndarray], step: float = 0.5) -> np.ndarray:
    out = [np.asarray(nodes[0], dtype=float)[None]]
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / step)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.vstack(out)


def _hand(rng: np.random.Generator, path: np.ndarray, noise: StrokeNoise) -> np.ndarray:
    """Wobble, uneven resampling, jitter and a random drawing direction."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = s[-1]
    # Hand wobble: a smooth 2D displacement, two random sinusoids along the stroke.
    u = s / max(L, 1e-9)
    amp = noise.wobble_frac * L
    off = np.zeros_like(path)
    for _ in range(2):
        k = rng.uniform(0.5, 2.0)
        off += (
            amp
            * rng.normal(size=2)
            * np.sin(2 * np.pi * k * u + rng.uniform(0, 2 * np.pi))[:, None]
            / math.sqrt(2)
        )
    path = path + off
    # Uneven sampling: a random, smoothly varying pen speed.
    n = int(round(math.exp(rng.uniform(math.log(noise.n_points[0]), math.log(noise.n_points[1])))))
    t = np.linspace(0.0, 1.0, n)
    speed = 1.0 + 0.7 * np.sin(2 * np.pi * rng.uniform(0.5, 3.0) * t + rng.uniform(0, 6.3))
    speed *= rng.uniform(0.6, 1.4, size=n)
    q = np.concatenate([[0.0], np.cumsum(speed[1:])])
    q *= L / q[-1]
    P = np.column_stack([np.interp(q, s, path[:, 0]), np.interp(q, s, path[:, 1])])
    P += rng.normal(scale=rng.uniform(*noise.jitter_px), size=P.shape)
    return P[::-1].copy() if rng.random() < 0.5 else P


def synth_limb_stroke(
    rng: np.random.Generator, root, mid, tip, noise: StrokeNoise = StrokeNoise()
) -> np.ndarray:
    """A hand-drawn-looking stroke over the 2D limb root -> mid -> tip, (N, 2)."""
    root, mid, tip = (np.asarray(p, dtype=float) for p in (root, mid, tip))
    u1, u2 = _unit(mid - root), _unit(tip - mid)
    l1, l2 = float(np.linalg.norm(mid - root)), float(np.linalg.norm(tip - mid))
    d = rng.uniform(0.0, noise.corner_frac) * min(l1, l2)
    t = np.linspace(0.0, 1.0, 25)[:, None]
    a, b = mid - d * u1, mid + d * u2
    corner = (1 - t) ** 2 * a + 2 * (1 - t) * t * mid + t**2 * b
    start = root - rng.uniform(*noise.overshoot_px) * u1
    end = tip + rng.uniform(*noise.overshoot_px) * u2
    nodes = [start, *corner, end]
    for i, (p, u) in enumerate(((start, -u1), (end, u2))):
        if rng.random() < noise.hook_prob:
            ang = math.atan2(u[1], u[0]) + rng.choice([-1, 1]) * rng.uniform(1.5, 2.6)
            h = p + rng.uniform(*noise.hook_px) * np.array([math.cos(ang), math.sin(ang)])
            nodes = [h, *nodes] if i == 0 else [*nodes, h]
    return _hand(rng, _dense(nodes), noise)


def _catmull_rom(P: np.ndarray, per: int = 40) -> np.ndarray:
    Q = np.vstack([2 * P[0] - P[1], P, 2 * P[-1] - P[-2]])
    out = [P[:1]]
    t = np.linspace(0, 1, per + 1)[1:, None]
    for i in range(1, len(Q) - 2):
        p0, p1, p2, p3 = Q[i - 1], Q[i], Q[i + 1], Q[i + 2]
        out.append(
            0.5
            * (
                2 * p1
                + (-p0 + p2) * t
                + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2
                + (-p0 + 3 * p1 - 3 * p2 + p3) * t**3
            )
        )
    return np.vstack(out)


def synth_spine_stroke(
    rng: np.random.Generator, points, noise: StrokeNoise = StrokeNoise()
) -> np.ndarray:
    """A hand-drawn-looking smooth curve through the 2D spinal points, (N, 2)."""
    P = np.asarray(points, dtype=float)
    start = P[0] - rng.uniform(*noise.spine_overshoot_px) * _unit(P[1] - P[0])
    end = P[-1] + rng.uniform(*noise.spine_overshoot_px) * _unit(P[-1] - P[-2])
    curve = _catmull_rom(np.vstack([start, P[1:-1], end]))
    return _hand(rng, _dense(list(curve)), noise)


def _angle_deg(u, v) -> float:
    u, v = _unit(np.asarray(u, float)), _unit(np.asarray(v, float))
    return math.degrees(math.acos(float(np.clip(u @ v, -1.0, 1.0))))


# --- one test case -------------------------------------------------------------------------


def hint_pose(ch: Character, x: np.ndarray) -> np.ndarray:
    """The application's 'current pose' before sketching: the neutral pose placed on the
    person (true root translation and orientation, joint coordinates 0)."""
    h = ch.neutral_pose()
    h[:6] = x[:6]
    return h


#: The constraint variants evaluated: the paper's (one point, two orientations per
#: limb) and the same plus the stroke ends on the limb's root and tip joints.
VARIANTS: dict[str, float | None] = {"sketch": None, "sketch_with_ends": DEFAULT_END_SIGMA_PX}


def sketch_case(
    ch: Character,
    x: np.ndarray,
    cam,
    rng: np.random.Generator,
    noise: StrokeNoise = StrokeNoise(),
    sigma_px: float | None = None,
    sigma_dir: float | None = None,
    spine_sigma_px: float | None = None,
    variants: dict[str, float | None] | None = None,
    *,
    skeleton: Character | None = None,
    solver_camera=None,
    hint: np.ndarray | None = None,
) -> tuple[dict[str, ConstraintSet], dict]:
    """The five synthetic sketches of pose x in camera cam: one constraint set per
    variant (name -> ``end_sigma_px``; default: the paper's only) from the same strokes,
    and the stroke-recovery measurements of the first (joint px, orientation deg,
    inference, failures).  Every stroke is oriented, and its limb inferred, on
    :func:`hint_pose`.  The honest case: strokes over ``skeleton`` (the subject's own),
    constraints in ``solver_camera`` (the photo's default camera), oriented on ``hint``
    (the pose the window starts from)."""
    variants = {"sketch": None} if variants is None else variants
    scam = cam if solver_camera is None else solver_camera
    csets = {v: ConstraintSet(ch, cameras={"photo": scam}) for v in variants}
    first = next(iter(variants))
    P = K.joint_positions(skeleton or ch, x)
    info: dict = {
        "joint_px": [],
        "orient_deg": [],
        "spine_px": [],
        "inferred_ok": [],
        "flipped": 0,
        "straight": 0,
        "failed": [],
        "strokes": {},
    }
    uv = cam.project(P[[ch.joint_index(j) for j in SPINE_JOINTS]])
    curve = synth_spine_stroke(rng, uv, noise)
    info["strokes"]["spine"] = curve
    xh = hint_pose(ch, x) if hint is None else hint
    try:
        sids = {
            v: add_spine_sketch(cs, curve, x=xh, sigma_px=spine_sigma_px or sigma_px)
            for v, cs in csets.items()
        }
        pts = np.array(get_sketch(csets[first], sids[first])["derived"]["points"])
        info["spine_px"] += np.linalg.norm(pts - uv, axis=1).tolist()
    except SketchError as exc:
        info["failed"].append(f"spine: {exc}")
    for limb, chain in LIMBS.items():
        uv = cam.project(P[[ch.joint_index(j) for j in chain]])
        stroke = synth_limb_stroke(rng, *uv, noise)
        info["strokes"][limb] = stroke
        try:
            info["inferred_ok"].append(infer_limb(ch, scam, stroke, xh) == limb)
        except SketchError:
            info["inferred_ok"].append(False)
        try:
            sids = {
                v: add_limb_sketch(
                    cs,
                    stroke,
                    limb=limb,
                    x=xh,
                    sigma_px=sigma_px,
                    sigma_dir=sigma_dir,
                    end_sigma_px=variants[v],
                )
                for v, cs in csets.items()
            }
        except SketchError as exc:
            info["failed"].append(f"{limb}: {exc}")
            continue
        d = get_sketch(csets[first], sids[first])["derived"]
        a = [
            _angle_deg(d["directions"][0], uv[1] - uv[0]),
            _angle_deg(d["directions"][1], uv[2] - uv[1]),
        ]
        info["orient_deg"] += a
        info["flipped"] += min(a) > 90.0  # oriented tip -> root
        if d["straight"]:
            info["straight"] += 1
        else:
            info["joint_px"].append(float(np.linalg.norm(np.array(d["joint"]) - uv[1])))
    return csets, info


# --- the evaluation ----------------------------------------------------------------------


def _stats(v: list[float], nd: int = 2) -> dict:
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "mean": round(float(a.mean()), nd),
        "median": round(float(np.median(a)), nd),
        "p90": round(float(np.percentile(a, 90)), nd),
        "n": int(a.size),
    }


class _BestOfHypotheses:
    """A solver that searches ``n`` depth hypotheses and answers with the best."""

    def __init__(self, solver: Solver, n: int):
        self.solver, self.n = solver, n

    def solve(self, cset, starts=None):
        return self.solver.solve(cset, starts=starts, hypotheses=self.n)


def run_sketch_eval(
    ch: Character,
    db: PoseDatabase,
    mfa,
    quick: bool = False,
    n_test: int | None = None,
    seed: int = 0,
    log: Callable[[str], None] | None = None,
    *,
    sigma_px: float | None = None,
    sigma_dir: float | None = None,
    spine_sigma_px: float | None = None,
    noise: StrokeNoise = StrokeNoise(),
    variants: dict[str, float | None] = VARIANTS,
    max_seconds: float = 5.0,
    max_iterations: int = 1000,
    skeletons: dict[str, Character] | None = None,
) -> dict:
    """The sketch protocol on held-out poses (module doc); a JSON-able dict with one
    ``{"MFA": cm, "IK": cm, "MFA_flips": cm}`` entry per constraint variant: the ideal
    case as ``"<variant>_ideal"`` (the model's own skeleton, the true camera, PA-MPJPE
    over all joints) and, given ``skeletons`` (subject -> own skeleton,
    :mod:`core.data.subjects`), the honest case as ``"<variant>"`` (the strokes drawn over
    the subject's own skeleton in a photo camera, solved in the photo's default camera
    from the window's starting pose, PA-MPJPE over the 14 points of the photo case)
    with ``"sketch_floor_cm"``, the model fitted to the truth in 3D."""
    from core.annotate.posing import default_camera
    from core.evaluation import photo as EP

    t0 = time.perf_counter()
    n = n_test or (30 if quick else 200)
    _, test = train_test_split(db)
    rng = np.random.default_rng(seed)
    X = db.pose_vectors[np.sort(rng.choice(test, min(n, len(test)), replace=False))]
    crng = np.random.default_rng(seed + 11)
    cams = [random_camera(crng, x, ch) for x in X]
    starts = [np.concatenate([np.zeros(6), m[: ch.n_coords]]) for m in mfa.means_]
    opts = SolveOptions(max_seconds=max_seconds, max_iterations=max_iterations)
    solvers = {
        "MFA": Solver(ch, mfa, opts),
        "IK": Solver(ch, None, opts),
        # what posetrace solve does by default: also search depth-flipped limbs
        "MFA_flips": _BestOfHypotheses(Solver(ch, mfa, opts), 3),
    }
    kw = {"sigma_px": sigma_px, "sigma_dir": sigma_dir, "spine_sigma_px": spine_sigma_px}
    items = [{"x": x, "cam": c} for x, c in zip(X, cams, strict=True)]
    ideal = _protocol(ch, items, solvers, starts, variants, noise, seed, kw, log, "ideal")
    out: dict = {f"{v}_ideal": ideal["means"][v] for v in variants}
    out.update(
        {
            "joint_px_median": ideal["joint_px_median"],
            "orientation_deg_median": ideal["orientation_deg_median"],
            "details": {"ideal": ideal["details"]},
        }
    )
    hon_subjects: list[str] = []
    if skeletons:
        idx = test[np.isin(db.subjects[test], sorted(skeletons))]
        if len(idx):
            hrng = np.random.default_rng(seed + 31)
            idx = np.sort(hrng.choice(idx, min(n, len(idx)), replace=False))
            Xh, subj = db.pose_vectors[idx], db.subjects[idx]
            hon_subjects = sorted(set(subj.tolist()))
            cases = EP.make_cases(ch, Xh, subj, skeletons, seed)
            start_pose = ch.neutral_pose()  # what the window shows before any click
            hitems = [
                {
                    "x": c.x,
                    "cam": c.true_camera,
                    "skeleton": skeletons[c.subject],
                    "solver_camera": default_camera(ch, c.true_camera.width, c.true_camera.height),
                    "hint": start_pose,
                    "case": c,
                }
                for c in cases
            ]
            hon = _protocol(ch, hitems, solvers, starts, variants, noise, seed, kw, log, "honest")
            out.update({v: hon["means"][v] for v in variants})
            out["details"]["honest"] = hon["details"]
            fl = EP.floors(ch, cases)
            out["sketch_floor_cm"] = fl["mean_cm"]
            out["details"]["honest"]["floor"] = fl
    for v in variants:
        for key in (f"{v}_ideal", v):
            if key in out and out[key]["IK"] > 0:
                out.setdefault("mfa_ik_ratio", {})[key] = round(out[key]["MFA"] / out[key]["IK"], 3)
    out["config"] = {
        "n_test": len(X),
        "test_subjects": sorted(set(db.subjects[test].tolist())),
        "honest_subjects": hon_subjects,
        "sigma_px": sigma_px or DEFAULT_SIGMA_PX,
        "sigma_dir": sigma_dir or DEFAULT_SIGMA_DIR,
        "spine_sigma_px": spine_sigma_px or sigma_px or DEFAULT_SIGMA_PX,
        "variants_end_sigma_px": dict(variants),
        "noise": {k: v for k, v in noise.__dict__.items()},
        "starts": "MFA component means (every method); MFA_flips: best of 3 depth "
        "hypotheses, as posetrace solve",
        "max_seconds": max_seconds,
        "max_iterations": max_iterations,
        "seed": seed,
    }
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def _protocol(ch, items, solvers, starts, variants, noise, seed, kw, log, tag) -> dict:
    """Sketch, solve and score every item (``x``, ``cam`` and, for the honest case,
    ``skeleton``, ``solver_camera``, ``hint``, ``case``)."""
    from core.evaluation import photo as EP

    srng = np.random.default_rng(seed + 23)
    keys = [(v, m) for v in variants for m in solvers]
    err: dict[tuple, list[float]] = {k: [] for k in keys}
    reproj: dict[tuple, list[float]] = {k: [] for k in keys}
    ms: dict[tuple, list[float]] = {k: [] for k in keys}
    rec = {
        "joint_px": [],
        "orient_deg": [],
        "spine_px": [],
        "inferred_ok": [],
        "straight": 0,
        "flipped": 0,
    }
    failed: list[str] = []
    n_limbs = 0
    photo = [ch.joint_index(j) for lim in LIMBS.values() for j in lim] + [
        ch.joint_index(j) for j in SPINE_JOINTS
    ]
    for i, it in enumerate(items):
        x, cam, sk = it["x"], it["cam"], it.get("skeleton")
        csets, info = sketch_case(
            ch,
            x,
            cam,
            srng,
            noise,
            kw["sigma_px"],
            kw["sigma_dir"],
            kw["spine_sigma_px"],
            variants,
            skeleton=sk,
            solver_camera=it.get("solver_camera"),
            hint=it.get("hint"),
        )
        for k in ("joint_px", "orient_deg", "spine_px", "inferred_ok"):
            rec[k] += info[k]
        rec["straight"] += info["straight"]
        rec["flipped"] += info["flipped"]
        n_limbs += len(LIMBS)
        failed += [f"pose {i}: {f}" for f in info["failed"]]
        P = K.joint_positions(sk or ch, x)
        y = cam.project(P[photo])
        scam = it.get("solver_camera") or cam
        for v, m in keys:
            t1 = time.perf_counter()
            r = solvers[m].solve(csets[v], starts=starts)
            ms[v, m].append((time.perf_counter() - t1) * 1e3)
            Q = K.joint_positions(ch, r.x)
            if "case" in it:
                err[v, m].append(EP.score_cm(ch, r.x, it["case"]))
            else:
                err[v, m].append(100 * pa_mpjpe(Q, P))
            reproj[v, m].append(float(np.linalg.norm(scam.project(Q[photo]) - y, axis=1).mean()))
        if log and (i + 1) % 10 == 0:
            log(
                f"  {tag} {i + 1}/{len(items)} poses: PA-MPJPE "
                + ", ".join(f"{v} {m} {np.mean(err[v, m]):.2f} cm" for v, m in keys)
            )

    def per(d: dict, f) -> dict:
        return {v: {m: f(d[v, m]) for m in solvers} for v in variants}

    return {
        "means": per(err, lambda e: round(float(np.mean(e)), 3)),
        "joint_px_median": round(float(np.median(rec["joint_px"])), 3),
        "orientation_deg_median": round(float(np.median(rec["orient_deg"])), 3),
        "details": {
            "pa_mpjpe_cm": per(err, _stats),
            "reprojection_px": per(reproj, _stats),
            "solve_ms": per(ms, lambda e: _stats(e, 1)),
            "joint_px": _stats(rec["joint_px"]),
            "orientation_deg": _stats(rec["orient_deg"]),
            "spine_point_px": _stats(rec["spine_px"]),
            "straight_strokes": rec["straight"],
            "flipped_strokes": rec["flipped"],
            "limb_strokes": n_limbs,
            "limb_inference_accuracy": round(float(np.mean(rec["inferred_ok"])), 4),
            "failed_strokes": len(failed),
            "failures": failed[:10],
        },
    }


# --- a picture ---------------------------------------------------------------------------


def example_png(
    path,
    ch: Character,
    mfa,
    x: np.ndarray,
    cam,
    seed: int = 0,
    limb: str | None = None,
    cell: int = 360,
    variants: dict[str, float | None] = VARIANTS,
) -> dict:
    """One row per constraint variant, three panels each: the photo view (ground truth
    grey, strokes blue, Hough segments green, detected joints / spine points red, the
    MFA solution orange), the same zoomed on ``limb``, and both poses seen from 90
    degrees to the side (depth); ``limb`` None zooms on the most bent stroke.  Returns
    each variant's PA-MPJPE and reprojection error and the stroke recovery."""
    import cv2

    from core.photo.plot import draw_pose, view_camera, write_png

    csets, info = sketch_case(ch, x, cam, np.random.default_rng(seed), variants=variants)
    starts = [np.concatenate([np.zeros(6), m[: ch.n_coords]]) for m in mfa.means_]
    P_true = K.joint_positions(ch, x)
    uv_true = cam.project(P_true)
    if limb is None:
        bends = {
            r["limb"]: r["derived"]["bend_deg"]
            for r in next(iter(csets.values())).sketches
            if r["kind"] == "limb"
        }
        limb = max(bends, key=bends.get) if bends else "left_arm"
    grey, blue, green, red = (170, 170, 170), (200, 90, 20), (40, 160, 40), (30, 30, 220)
    orange, black = (0, 140, 255), (0, 0, 0)
    font = cv2.FONT_HERSHEY_SIMPLEX

    def panel(cset, uv_sol, lo, span, zoom: bool) -> np.ndarray:
        k = cell / span
        img = np.full((cell, cell, 3), 255, np.uint8)

        def pt(p):
            q = (np.asarray(p, float) - lo) * k
            return (int(round(q[0])), int(round(q[1])))

        for uv, colour, th in ((uv_true, grey, 7 if zoom else 5), (uv_sol, orange, 2)):
            for j, jt in enumerate(ch.joints):
                if jt.parent >= 0:
                    cv2.line(img, pt(uv[jt.parent]), pt(uv[j]), colour, th, cv2.LINE_AA)
        for name, st in info["strokes"].items():
            if not zoom or name == limb:
                q = np.round((st - lo) * k).astype(np.int32)
                cv2.polylines(img, [q], False, blue, 1, cv2.LINE_AA)
        for rec in cset.sketches:
            d = rec["derived"]
            if rec["kind"] == "limb" and (not zoom or rec["limb"] == limb):
                for a, b in d["segments"]:
                    cv2.line(img, pt(a), pt(b), green, 2, cv2.LINE_AA)
                if d["joint"] is not None:
                    cv2.circle(img, pt(d["joint"]), 7 if zoom else 4, red, 2, cv2.LINE_AA)
                for e in d.get("ends", []):
                    cv2.drawMarker(img, pt(e), red, cv2.MARKER_TILTED_CROSS, 10, 2)
            elif rec["kind"] == "spine" and not zoom:
                for p in d["points"]:
                    cv2.drawMarker(img, pt(p), red, cv2.MARKER_CROSS, 8, 2)
        return img

    sols = {v: Solver(ch, mfa).solve(cset, starts=starts) for v, cset in csets.items()}
    # the full panel holds the truth, every stroke and every solution, with a margin
    seen = [uv_true, *info["strokes"].values()]
    seen += [cam.project(K.joint_positions(ch, r.x)) for r in sols.values()]
    allv = np.vstack([q for q in seen if len(q)])
    allv = allv[np.all(np.isfinite(allv), axis=1)]
    lo, hi = allv.min(0), allv.max(0)
    span = float((hi - lo).max()) * 1.3 + 1e-9
    lo_full = 0.5 * (lo + hi) - span / 2 - np.array([0.0, 0.05 * span])  # room for text
    allp = np.vstack([uv_true[[ch.joint_index(j) for j in LIMBS[limb]]], info["strokes"][limb]])
    lo2, hi2 = allp.min(0), allp.max(0)
    span2 = float((hi2 - lo2).max()) * 1.3
    lo_zoom = 0.5 * (lo2 + hi2) - span2 / 2
    fwd = cam.R[2]  # optical axis in the world: view from 90 degrees to its side
    az = math.degrees(math.atan2(-fwd[0], -fwd[2])) + 90.0
    rows, out = [], {}
    for v, cset in csets.items():
        res = sols[v]
        P_sol = K.joint_positions(ch, res.x)
        uv_sol = cam.project(P_sol)
        full = panel(cset, uv_sol, lo_full, span, False)
        zoom = panel(cset, uv_sol, lo_zoom, span2, True)
        side = np.full((cell, cell, 3), 255, np.uint8)
        vc = view_camera(np.vstack([P_true, P_sol]), cell, cell, azimuth_deg=az, elevation_deg=5)
        draw_pose(side, ch, x, vc, thickness=5, colour=grey)
        draw_pose(side, ch, res.x, vc, thickness=2, colour=orange)
        err = 100 * pa_mpjpe(P_sol, P_true)
        rp = float(np.linalg.norm(uv_sol - uv_true, axis=1).mean())
        out[v] = {"pa_mpjpe_cm": round(err, 2), "reprojection_px": round(rp, 1)}
        cv2.putText(full, f"{v}: {len(cset)} constraints, MFA", (6, 16), font, 0.45, black, 1)
        cv2.putText(full, f"reprojection {rp:.1f} px (all joints)", (6, 34), font, 0.45, black, 1)
        cv2.putText(zoom, f"{limb}: stroke, Hough segments, joint", (6, 16), font, 0.45, black, 1)
        cv2.putText(side, f"side view: PA-MPJPE {err:.1f} cm", (6, 16), font, 0.45, black, 1)
        row = np.hstack([full, zoom, side])
        row[:, [cell - 1, cell, 2 * cell - 1, 2 * cell]] = 0
        row[-2:] = 0
        rows.append(row)
    write_png(path, np.vstack(rows))
    out["joint_px"] = [round(float(v), 2) for v in info["joint_px"]]
    out["orientation_deg"] = [round(float(v), 2) for v in info["orient_deg"]]
    return out


def example_from_database(path, ch: Character, db: PoseDatabase, mfa, seed: int = 7) -> dict:
    """:func:`example_png` for a random held-out pose and camera (``seed`` picks both;
    ``docs/images/sketch_example.png`` is seed 7)."""
    _, test = train_test_split(db)
    rng = np.random.default_rng(seed)
    x = db.pose_vectors[rng.choice(test)]
    cam = random_camera(rng, x, ch)
    return example_png(path, ch, mfa, x, cam, seed=seed)


__all__ = [
    "VARIANTS",
    "StrokeNoise",
    "example_from_database",
    "example_png",
    "hint_pose",
    "run_sketch_eval",
    "sketch_case",
    "synth_limb_stroke",
    "synth_spine_stroke",
]
