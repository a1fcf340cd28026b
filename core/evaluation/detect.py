"""``posetrace eval --detect``: how good BlazePose's automatic keypoints are, and what
posetrace makes of them.

Real photos (the labelled people of a photos folder with ``annotations.json``): every
photo is detected (all people); labelled and detected people are paired one to one by
box overlap, the most overlapping pair first (IoU > 0.1; a labelled person left without
a partner is a *failure*). Against the
labels: per joint median error in pixels and PCK@0.1, a joint being correct when within
0.1 x the longer side of the labelled box (Yang & Ramanan's PCK; MPII gives no box: the labelled joints' box grown by 10%); the joints of a
failed person count as misses. Each dataset labels its own hips and shoulders: the
error per joint shows the conventions (COCO's hips sit higher and wider than MPII's).
Then each matched person is solved twice, from the detections alone and from the
labels (as clicks), and the solved pose is projected back: its distance to the
*labels* (median over joints), the first against the second (the floor).

Mannequins (``render``: the sample-photo renderer, passed in by the command so that
core imports no renderer): held-out test-subject poses, random cameras, rendered as
wooden mannequins with a face cue (nose and eyes: BlazePose tells front from back by
the face; without one it mirrors the body about half the time). Scored by PA-MPJPE on
the 12 limb joints (shoulders, elbows, wrists, hips, knees, ankles, as posetrace body
points of :data:`core.photo.detect.MAPPING`), the same points for every method:
posetrace from the detections, from the true 2D clicks (2 px noise), each with and
without the depth term (the detector's limb directions), first hypothesis and best of
3; and BlazePose's own world landmarks. ``first_is_best_pct``: how often the first of
the 3 hypotheses is the best by PA-MPJPE over the 31 joints (as ``posetrace eval``'s
photo case, 74.5% there).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from core.annotate.posing import default_camera
from core.body import kinematics as K
from core.geometry.metrics import pa_mpjpe
from core.photo import detect as D
from core.solve.constraints import ConstraintSet, Point2D

#: The 12 limb joints scored everywhere (BlazePose names = landmark names).
LIMB = (
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
SCORED = (*LIMB, "nose")


def _pct(a) -> float:
    return round(100.0 * float(np.mean(a)), 1) if len(a) else math.nan


def _r(v, n=2):
    return round(float(v), n) if v is not None and np.isfinite(v) else None


def _label_constraints(ch, rec: dict, cam) -> ConstraintSet:
    """The labels as clicks (sigma 2 px), through the COCO mapping of core.photo.keypoints."""
    from core.photo.keypoints import body_point

    cset = ConstraintSet(ch, cameras={"photo": cam})
    for n, (x, y, _f) in rec["joints"].items():
        if n not in SCORED:
            continue
        bp = body_point(ch, n)
        cset.add(Point2D(point=bp, target=(x, y), camera="photo", sigma=2.0, id=f"lab-{n}"))
    return cset


def _reproj_vs_labels(ch, x, cam, rec) -> float:
    from core.photo.keypoints import body_point

    names = [n for n in rec["joints"] if n in SCORED]
    pts = K.compile_points(
        ch, [ch.body_point(n) if n != "nose" else _bp(ch, body_point(ch, n)) for n in names]
    )
    P, _ = K.point_jacobian(ch, x, pts)
    pix = cam.project(P)
    lab = np.array([rec["joints"][n][:2] for n in names])
    return float(np.median(np.linalg.norm(pix - lab, axis=1)))


def _bp(ch, spec):
    from core.solve.constraints import resolve_point

    return resolve_point(ch, spec, "body point")


def label_box(rec: dict) -> tuple[float, float, float, float]:
    """The labelled person's box; MPII gives none (a centre and a scale): there the box
    around the labelled joints, grown by 10% on each side."""
    if "bbox" in rec:
        return tuple(float(v) for v in rec["bbox"])  # type: ignore[return-value]
    xy = np.array([v[:2] for v in rec["joints"].values()], dtype=float)
    lo, hi = xy.min(0), xy.max(0)
    pad = 0.1 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    return (float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]))


def match_people(recs: list[dict], people: list[D.DetectedPerson]) -> dict[int, int]:
    """Labelled person -> detected person, one to one by box overlap: the pair that
    overlaps most first (IoU > 0.1; the labels' boxes only, never their joints). A
    labelled person left without a partner is a detection failure."""
    pairs = sorted(
        (
            (D.iou(tuple(rec["bbox"]), p.box), r, k)
            for r, rec in enumerate(recs)
            for k, p in enumerate(people)
        ),
        reverse=True,
    )
    match: dict[int, int] = {}
    used: set[int] = set()
    for iou, r, k in pairs:
        if iou <= 0.1:
            break
        if r not in match and k not in used:
            match[r] = k
            used.add(k)
    return match


def real_photos(ch, solver, photos: Path, detector: D.BlazePose, progress=None) -> dict:
    ann = json.loads((photos / "annotations.json").read_text())
    for r in ann:
        r["bbox"] = list(label_box(r))
    by_image: dict[str, list[dict]] = {}
    for r in ann:
        by_image.setdefault(r["image"], []).append(r)
    errs: dict[str, list[float]] = {n: [] for n in SCORED}
    rel: list[float] = []  # error / the detected box's diagonal (the sigma's scale)
    hits: list[bool] = []
    failures = 0
    reproj_det, reproj_lab, secs = [], [], []
    for image, recs in by_image.items():
        t0 = time.perf_counter()
        people = detector.detect(photos / image)
        t_detect = time.perf_counter() - t0
        h, w = D.read_rgb(photos / image).shape[:2]
        cam = default_camera(ch, w, h)
        match = match_people(recs, people)
        for r, rec in enumerate(recs):
            joints = {n: v for n, v in rec["joints"].items() if n in SCORED}
            thr = 0.1 * max(rec["bbox"][2], rec["bbox"][3])
            if r not in match:
                failures += 1
                hits.extend([False] * len(joints))
                continue
            p = people[match[r]]
            for n, (x, y, _f) in joints.items():
                e = float(np.hypot(*(p.keypoints[D.INDEX[n]] - (x, y))))
                errs[n].append(e)
                rel.append(e / max(p.diagonal, 1.0))
                hits.append(e <= thr)
            t1 = time.perf_counter()
            cset = ConstraintSet(ch, cameras={"photo": cam})
            cset.extend(D.to_constraints(ch, p, "photo"))
            r_det = solver.solve(cset, hypotheses=3)
            secs.append(t_detect / max(len(recs), 1) + time.perf_counter() - t1)
            r_lab = solver.solve(_label_constraints(ch, rec, cam), hypotheses=3)
            reproj_det.append(_reproj_vs_labels(ch, r_det.x, cam, rec))
            reproj_lab.append(_reproj_vs_labels(ch, r_lab.x, cam, rec))
        if progress:
            progress()
    median_px = {n: _r(np.median(v), 1) for n, v in errs.items() if v}
    return {
        "people": len(ann),
        "failures": failures,
        "median_px": median_px,
        "pck_0.1": round(float(np.mean(hits)), 4),
        "median_error_per_box_diagonal": _r(np.median(rel), 4),
        "solve_reproj_vs_labels_px": {
            "from_detections": _r(np.median(reproj_det), 1),
            "from_labels": _r(np.median(reproj_lab), 1),
        },
        "seconds_per_photo": {
            "median": _r(np.median(secs), 3),
            "p95": _r(np.percentile(secs, 95), 3),
        },
    }


# --- mannequins ------------------------------------------------------------------------------


def _limb_points(ch):
    return K.compile_points(ch, [_bp(ch, D.body_point(n)) for n in LIMB])


def _clicks(ch, x, cam, rng, sigma=2.0) -> ConstraintSet:
    from core.body.skeleton import PHOTO_JOINTS

    cset = ConstraintSet(ch, cameras={"photo": cam})
    P, _ = K.point_jacobian(ch, x, K.compile_points(ch, [ch.body_point(n) for n in PHOTO_JOINTS]))
    pix = cam.project(P) + rng.normal(scale=sigma, size=(len(PHOTO_JOINTS), 2))
    for n, xy in zip(PHOTO_JOINTS, pix, strict=True):
        cset.add(Point2D(point=n, target=tuple(xy), camera="photo", sigma=sigma, id=f"c-{n}"))
    return cset


def side_swapped(ch, person: D.DetectedPerson, x, cam) -> bool:
    """Whether BlazePose put the person's left on the right (mirrored) here."""
    pts = _limb_points(ch)
    P, _ = K.point_jacobian(ch, x, pts)
    pix = cam.project(P)
    kp = person.keypoints[[D.INDEX[n] for n in LIMB]]
    swap = [
        LIMB.index(n.replace("left", "L").replace("right", "left").replace("L", "right"))
        for n in LIMB
    ]
    return float(np.linalg.norm(kp[swap] - pix, axis=1).sum()) < float(
        np.linalg.norm(kp - pix, axis=1).sum()
    )


def mannequins(
    ch,
    solver,
    X: np.ndarray,
    render: Callable,
    detector: D.BlazePose,
    seed: int = 0,
    progress=None,
) -> dict:
    from core.evaluation.evaluate import random_camera

    rng = np.random.default_rng(seed)
    pts = _limb_points(ch)
    rows: dict[str, list[tuple[float, float, bool]]] = {
        k: [] for k in ("detections", "detections_depth", "clicks", "clicks_depth")
    }
    world, swaps, missed = [], 0, 0
    for x in X:
        cam = random_camera(rng, x, ch)
        img = render(ch, x, cam)
        people = detector.detect(img)
        if progress:
            progress()
        if not people:
            missed += 1
            continue
        p = people[0]
        swaps += int(side_swapped(ch, p, x, cam))
        Pt, _ = K.point_jacobian(ch, x, pts)
        Jt = K.joint_positions(ch, x)
        world.append(100 * pa_mpjpe(p.world[[D.INDEX[n] for n in LIMB]], Pt))
        clicks = _clicks(ch, x, cam, rng)
        for key, depth in (("detections", False), ("detections_depth", True)):
            cset = ConstraintSet(ch, cameras={"photo": cam})
            cset.extend(D.to_constraints(ch, p, "photo", depth=depth))
            rows[key].append(_score(ch, solver.solve(cset, hypotheses=3), pts, Pt, Jt))
        rows["clicks"].append(_score(ch, solver.solve(clicks, hypotheses=3), pts, Pt, Jt))
        clicks.extend(D.depth_constraints(p, "photo"))
        rows["clicks_depth"].append(_score(ch, solver.solve(clicks, hypotheses=3), pts, Pt, Jt))

    def summary(key):
        r = np.array(rows[key], dtype=float)
        return {"first": _r(r[:, 0].mean()), "best_of_3": _r(r[:, 1].mean())}

    return {
        "n": len(X),
        "detector_missed": missed,
        "side_swaps": swaps,
        "from_detections_cm": summary("detections"),
        "with_depth_term_cm": summary("detections_depth"),
        "from_clicks_cm": summary("clicks"),
        "clicks_with_depth_term_cm": summary("clicks_depth"),
        "blazepose_world_cm": _r(np.mean(world)),
        "first_is_best_pct": {
            "detections": _pct([r[2] for r in rows["detections"]]),
            "detections_depth_term": _pct([r[2] for r in rows["detections_depth"]]),
            "clicks": _pct([r[2] for r in rows["clicks"]]),
            "clicks_depth_term": _pct([r[2] for r in rows["clicks_depth"]]),
        },
    }


def _score(ch, res, pts, Pt, Jt) -> tuple[float, float, bool]:
    """(first, best of the hypotheses) PA-MPJPE cm on the limb points, and whether the
    first is the best on the 31 joints."""
    hyps = res.hypotheses or [res]
    limb = [100 * pa_mpjpe(K.point_jacobian(ch, h.x, pts)[0], Pt) for h in hyps]
    joints = [pa_mpjpe(K.joint_positions(ch, h.x), Jt) for h in hyps]
    return limb[0], min(limb), bool(int(np.argmin(joints)) == 0)


def run(
    ch,
    prior,
    photos: Path | None,
    X: np.ndarray | None,
    render: Callable | None,
    max_seconds: float = 10.0,
    progress=None,
) -> dict:
    from core.solve.options import SolveOptions
    from core.solve.solver import Solver

    solver = Solver(ch, prior, SolveOptions(max_seconds=max_seconds, candidates=10))
    out: dict = {}
    with D.BlazePose() as det:
        if photos is not None:
            out.update(real_photos(ch, solver, photos, det, progress))
    with D.BlazePose(max_people=1) as det:  # one mannequin per render
        if X is not None and render is not None:
            out["mannequin"] = mannequins(ch, solver, X, render, det, progress=progress)
    return {"detect": out}


# --- the mapping fit ----------------------------------------------------------------------------

#: The bone each BlazePose point is attached to when fitted, and the landmark it starts
#: from. Shoulders ride on the clavicle and hips on the pelvis (the surface points a
#: detector sees move with the torso, not with the upper arm or thigh); the others sit
#: at the end of the bone above them.
ATTACH: dict[str, tuple[str, str]] = {
    "left_shoulder": ("lclavicle", "left_shoulder"), "right_shoulder": ("rclavicle", "right_shoulder"),
    "left_elbow": ("lhumerus", "left_elbow"), "right_elbow": ("rhumerus", "right_elbow"),
    "left_wrist": ("lradius", "left_wrist"), "right_wrist": ("rradius", "right_wrist"),
    "left_hip": ("root", "left_hip"), "right_hip": ("root", "right_hip"),
    "left_knee": ("lfemur", "left_knee"), "right_knee": ("rfemur", "right_knee"),
    "left_ankle": ("ltibia", "left_ankle"), "right_ankle": ("rtibia", "right_ankle"),
    "left_foot_index": ("lfoot", "left_toe"), "right_foot_index": ("rfoot", "right_toe"),
}  # fmt: skip


def _start_offset(ch, joint: str, landmark: str) -> np.ndarray:
    x = ch.neutral_pose()
    P, W = K.world_transforms(ch, x)
    bp = ch.body_point(landmark)
    world = P[bp.joint] + W[bp.joint] @ bp.offset
    j = ch.joint_index(joint)
    return W[j].T @ (world - P[j])


def _pixels(ch, samples, joint: str, off: np.ndarray) -> np.ndarray:
    j = ch.joint_index(joint)
    return np.array([cam.project((P[j] + W[j] @ off)[None])[0] for P, W, cam, _p in samples])


def fit_mapping(ch, samples_raw: list, min_confidence: float = 0.5) -> dict:
    """Fit each BlazePose point's offset on its bone (robust least squares in pixels)
    over ``samples_raw`` = [(x, cam, person)]; mirrored detections are left out.
    Returns {name: {"joint", "offset", "start_px", "fitted_px", "n"}} (median pixel
    errors on these samples)."""
    from scipy.optimize import least_squares

    samples = []
    for x, cam, p in samples_raw:
        if side_swapped(ch, p, x, cam):
            continue
        P, W = K.world_transforms(ch, x)
        samples.append((P, W, cam, p))
    out = {}
    for name, (joint, start) in ATTACH.items():
        i = D.INDEX[name]
        use = [s for s in samples if s[3].confidence[i] >= min_confidence]
        if len(use) < 5:
            continue
        y = np.array([s[3].keypoints[i] for s in use])
        scale = np.array([s[3].diagonal for s in use])[:, None]
        o0 = _start_offset(ch, joint, start)

        def res(o, use=use, y=y, scale=scale, joint=joint):
            return ((_pixels(ch, use, joint, o) - y) / scale * 1000).ravel()

        fit = least_squares(res, o0, loss="soft_l1", f_scale=20.0)
        e0 = np.linalg.norm(_pixels(ch, use, joint, o0) - y, axis=1)
        e1 = np.linalg.norm(_pixels(ch, use, joint, fit.x) - y, axis=1)
        out[name] = {
            "joint": joint,
            "offset": [round(float(v), 4) for v in fit.x],
            "start_px": _r(np.median(e0), 1),
            "fitted_px": _r(np.median(e1), 1),
            "n": len(use),
        }
    return out


def mapping_errors(ch, samples_raw: list, mapping: dict, min_confidence: float = 0.5) -> dict:
    """Median pixel error per point of ``mapping`` ({name: body point}) on samples."""
    out = {}
    for name, bp in mapping.items():
        i = D.INDEX[name]
        e = []
        for x, cam, p in samples_raw:
            if p.confidence[i] < min_confidence or side_swapped(ch, p, x, cam):
                continue
            P, _ = K.point_jacobian(ch, x, K.compile_points(ch, [_bp(ch, bp)]))
            e.append(float(np.linalg.norm(cam.project(P)[0] - p.keypoints[i])))
        out[name] = _r(np.median(e), 1) if e else None
    return out


def render_samples(ch, X, render, detector, seed: int, progress=None) -> list:
    from core.evaluation.evaluate import random_camera

    rng = np.random.default_rng(seed)
    out = []
    for x in X:
        cam = random_camera(rng, x, ch)
        people = detector.detect(render(ch, x, cam))
        if people:
            out.append((x, cam, people[0]))
        if progress:
            progress()
    return out
