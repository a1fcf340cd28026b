"""``posetrace eval --effort``: how many joints a person must still correct after Detect.

For each target person (:mod:`core.evaluation.effort_cases`: the shared photos' 56
labelled people, mannequin renders with the hard cases), as a user meets it:

1. **Detect** as ``posetrace detect`` does (the person chosen automatically,
   :func:`core.photo.find.find_person`). When the
   chosen person is not the target (or nobody is found), the user picks the target
   with one click on its torso (the window's Pick the detected person, every person
   detected): ``picks`` counts these clicks.
2. **Solve** as ``posetrace solve`` does with a detected set (the adult figure, its
   proportions fitted, 3 hypotheses searched, the consensus first; the unsure points
   weak, :mod:`core.photo.repair`).

**Corrections**: of the 14 photo joints with a truth, those more than 0.1 x the
longer side of the person's box from where they are (or missing: a detected point
below the confidence threshold, nobody found). After detection: the detector's points
(the head: the nose, or the crown, head centre or upper neck constructed from the
face and the shoulders, :func:`core.photo.detect.head_neck_points`); after the solve: the
solved figure's points of the same meaning, projected through the photo's camera
(what the window draws). A target nobody was found for needs all of its joints.

Scored beside it: the 3D error of the solve (renders: PA-MPJPE in cm on the 12 limb
points, as ``eval --detect``) against BlazePose's own world landmarks; the solve's
reprojection against the labels (photos: median px over the limb joints and the nose,
as ``eval --detect``'s 14.4 px); nobody found and wrong person (over subjects); the
detect and solve times. Per target in ``"targets"``, summaries per group.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.annotate.posing import default_camera
from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS, Character
from core.evaluation.effort_cases import FIGURE_POINT, Target
from core.geometry.metrics import pa_mpjpe
from core.photo import detect as D

#: A joint needs correcting when further than this x the box's longer side (PCK@0.1).
TOLERANCE = 0.1
LIMB = PHOTO_JOINTS[2:]


@dataclass
class Pipeline:
    """Detect and solve as shipped: ``auto(rgb)`` -> (person or None, status text);
    ``pick(rgb, pixel)`` -> person or None (every person detected); ``solve(person,
    camera)`` -> a :class:`core.solve.solver.SolveResult`."""

    auto: Callable
    pick: Callable
    solve: Callable
    close: Callable = lambda: None
    #: (what auto found, the solve's result, width, height) -> a verdict's dict
    judge: Callable | None = None
    #: (the solved set's figure, result, camera) -> the photo joints worst first
    checks: Callable | None = None


def shipped_pipeline(ch: Character, prior, max_seconds: float = 10.0) -> Pipeline:
    """``posetrace detect`` + ``posetrace solve`` as they ship: the person an annotator
    means (:func:`core.photo.find.find_person`), a pick among every person found (the
    window's), the solve of ``posetrace solve`` (the adult, its proportions fitted)."""
    from core.photo.find import find_person, person_at
    from core.photo.repair import detected_set, solve_detected
    from core.solve.solver import SolveOptions, Solver

    det = D.BlazePose()
    solver = Solver(ch, prior, SolveOptions(max_seconds=max_seconds, candidates=10))

    def auto(rgb):
        found = find_person(det, rgb)
        return found.person, found.why, found

    seen: dict = {}  # the last image's people (its targets are picked one by one)

    def pick(rgb, pixel, current=None):
        if seen.get("image") is not rgb:
            seen.update(image=rgb, people=find_person(det, rgb, every=True).people)
        return person_at(det, rgb, pixel, seen["people"], current)

    def solve(person, cam):
        cset = detected_set(ch, person, cam)
        return solve_detected(solver, cset).result, cset

    def judge(found, res, width, height):
        from core.photo.verdict import verdict

        prior_energy = None if res is None else solver.prior_energy(res.x)
        return verdict(found, prior_energy, width, height).to_dict()

    def checks(cset, res):
        from core.photo.doubt import check_scores

        alts = [h.x for h in res.hypotheses[1:]]
        return [c.joint for c in check_scores(res.character(ch), cset, res.x, alts)]

    return Pipeline(auto, pick, solve, det.close, judge, checks)


# --- scoring -------------------------------------------------------------------------------


def _figure_pixels(ch: Character, res, cam, target: Target) -> dict[str, np.ndarray]:
    from core.photo.keypoints import nose_point
    from core.solve.constraints import resolve_point

    fig = res.character(ch)
    names = list(target.truth)
    specs = []
    for n in names:
        key = FIGURE_POINT[target.convention[n]]
        specs.append(nose_point(fig) if key == "nose" else key)
    pts = K.compile_points(
        fig, [resolve_point(fig, s, n) for s, n in zip(specs, names, strict=True)]
    )
    pix = cam.project(K.point_positions(fig, res.x, pts))
    return dict(zip(names, pix, strict=True))


def _detected_pixels(person: D.DetectedPerson, target: Target) -> dict[str, np.ndarray | None]:
    """The detector's point for each truth joint; None where it is below the threshold."""
    made = D.head_neck_points(person)
    out: dict[str, np.ndarray | None] = {}
    for n in target.truth:
        conv = target.convention[n]
        if n in LIMB:
            i = D.INDEX[n]
            ok = person.confidence[i] >= D.DEFAULT_MIN_CONFIDENCE
            out[n] = person.keypoints[i] if ok else None
        else:
            out[n] = made.get(conv)
    return out


def corrections(points: dict, target: Target) -> tuple[int, list[str]]:
    """How many truth joints are missing or further than the tolerance, and which."""
    tol = TOLERANCE * max(target.box[2], target.box[3])
    wrong = []
    for n, t in target.truth.items():
        p = points.get(n)
        if p is None or not np.all(np.isfinite(p)) or math.dist(tuple(p), t) > tol:
            wrong.append(n)
    return len(wrong), wrong


def is_target(person: D.DetectedPerson | None, target: Target) -> bool:
    """Whether a detected person is the target: its box overlaps the target's box more
    than any other person's of the image, and by more than 0.1 (IoU)."""
    if person is None:
        return False
    mine = D.iou(target.box, person.box)
    return mine > 0.1 and all(mine >= D.iou(b, person.box) for b in target.others)


def _reproj_px(figure_px: dict, target: Target) -> float | None:
    e = [
        math.dist(tuple(figure_px[n]), target.truth[n])
        for n in target.truth
        if n in LIMB or target.convention[n] == "nose"
    ]
    return float(np.median(e)) if e else None


def _limb_3d(ch: Character, res, person: D.DetectedPerson, target: Target) -> tuple[float, float]:
    """(posetrace, BlazePose world) PA-MPJPE in cm on the 12 limb points."""
    from core.evaluation.detect import LIMB as BP_LIMB
    from core.solve.constraints import resolve_point

    def pts(c):
        return K.compile_points(c, [resolve_point(c, D.body_point(n), n) for n in BP_LIMB])

    truth = K.point_positions(ch, target.x, pts(ch))
    fig = res.character(ch)
    mine = K.point_positions(fig, res.x, pts(fig))
    world = person.world[[D.INDEX[n] for n in BP_LIMB]]
    return 100 * pa_mpjpe(mine, truth), 100 * pa_mpjpe(world, truth)


def score_target(ch: Character, pipe: Pipeline, target: Target, rgb: np.ndarray) -> dict:
    """One target through the pipeline (see the module doc)."""
    cam = default_camera(ch, rgb.shape[1], rgb.shape[0])
    t0 = time.perf_counter()
    person, status, found = pipe.auto(rgb)
    t_detect = time.perf_counter() - t0
    row: dict = {
        "name": target.name,
        "kind": target.kind,
        "subject": target.subject,
        "joints": len(target.truth),
        "nobody": person is None,
        "status": status,
        "detect_s": round(t_detect, 3),
    }
    right = is_target(person, target)
    row["wrong_person"] = person is not None and not right
    row["picks"] = 0
    if not right:
        person = pipe.pick(rgb, target.pick, person)
        row["picks"] = 1
        if not is_target(person, target):
            person = None
    if person is None:
        n = len(target.truth)
        row.update(after_detect=n, after_solve=n, wrong_after_solve=list(target.truth))
        row["solve_s"] = 0.0
        if pipe.judge is not None:
            row["verdict"] = pipe.judge(
                found if row["picks"] == 0 else None, None, *rgb.shape[1::-1]
            )
        return row
    row["after_detect"], row["wrong_after_detect"] = corrections(
        _detected_pixels(person, target), target
    )
    t1 = time.perf_counter()
    res, cset = pipe.solve(person, cam)
    row["solve_s"] = round(time.perf_counter() - t1, 3)
    if pipe.judge is not None and row["picks"] == 0:  # the verdict on what Detect gave
        row["verdict"] = pipe.judge(found, res, *rgb.shape[1::-1])
    if pipe.checks is not None:
        row["check_order"] = pipe.checks(cset, res)
    fig = _figure_pixels(ch, res, cam, target)
    row["after_solve"], row["wrong_after_solve"] = corrections(fig, target)
    row["reproj_px"] = _reproj_px(fig, target)
    if target.is_render:
        row["pa_mpjpe_cm"], row["blazepose_world_cm"] = (
            round(v, 2) for v in _limb_3d(ch, res, person, target)
        )
    return row


# --- summaries -----------------------------------------------------------------------------------


def distribution(counts) -> dict:
    c = np.asarray(counts, dtype=float)
    if not len(c):
        return {}
    return {
        "mean": round(float(c.mean()), 2),
        "median": float(np.median(c)),
        "share_le3": round(float(np.mean(c <= 3)), 3),
        "share_le1": round(float(np.mean(c <= 1)), 3),
        "share_0": round(float(np.mean(c == 0)), 3),
    }


def _mean(v) -> float | None:
    return round(float(np.mean(v)), 2) if len(v) else None


def _checks_summary(rows: list[dict]) -> dict:
    """How many of the joints still wrong after the solve are among the 3 the check-me
    scores put first: of at most 3 per person (what 3 can hold), and of all."""
    hit = capped = total = 0
    for r in rows:
        wrong = set(r.get("wrong_after_solve", ()))
        if "check_order" not in r or not wrong:
            continue
        n = len(wrong & set(r["check_order"][:3]))
        hit += n
        capped += min(3, len(wrong))
        total += len(wrong)
    if not total:
        return {}
    return {
        "top3_hold_pct": round(100 * hit / capped, 1),
        "top3_hold_of_all_wrong_pct": round(100 * hit / total, 1),
    }


def summary(rows: list[dict]) -> dict:
    subj = [r for r in rows if r["subject"]]
    out = {
        "targets": len(rows),
        "after_detect": distribution([r["after_detect"] for r in rows]),
        "after_solve": distribution([r["after_solve"] for r in rows]),
        "solve_minus_detect_mean": round(
            float(np.mean([r["after_solve"] - r["after_detect"] for r in rows])), 3
        ),
        "subjects": len(subj),
        "nobody_found_pct": round(100 * float(np.mean([r["nobody"] for r in subj])), 1)
        if subj
        else None,
        "wrong_person_pct": round(100 * float(np.mean([r["wrong_person"] for r in subj])), 1)
        if subj
        else None,
        "picks": int(sum(r["picks"] for r in rows)),
    }
    pa = [r["pa_mpjpe_cm"] for r in rows if "pa_mpjpe_cm" in r]
    if pa:
        out["pa_mpjpe_cm"] = round(float(np.mean(pa)), 2)
        out["blazepose_world_cm"] = round(
            float(np.mean([r["blazepose_world_cm"] for r in rows if "pa_mpjpe_cm" in r])), 2
        )
        out["solved_3d"] = len(pa)
    rp = [r["reproj_px"] for r in rows if r.get("reproj_px") is not None]
    if rp and not any(r.get("pa_mpjpe_cm") is not None for r in rows):
        out["reproj_vs_labels_px"] = round(float(np.median(rp)), 1)
    out.update(_checks_summary(rows))
    judged = [r for r in rows if "verdict" in r]
    if judged:
        bad = [r for r in judged if r["verdict"]["level"] != "ok"]
        good = [r for r in judged if r["verdict"]["level"] == "ok"]
        out["said_unsure_pct"] = round(100 * len(bad) / len(judged), 1)
        out["corrections_when_said_unsure"] = _mean([r["after_solve"] for r in bad])
        out["corrections_when_said_ok"] = _mean([r["after_solve"] for r in good])
    total = [r["detect_s"] + r["solve_s"] for r in rows]
    out["seconds"] = {
        "detect_median": round(float(np.median([r["detect_s"] for r in rows])), 3),
        "solve_median": round(float(np.median([r["solve_s"] for r in rows])), 3),
        "total_median": round(float(np.median(total)), 3),
        "total_p95": round(float(np.percentile(total, 95)), 3),
    }
    return out


def run(
    ch: Character,
    prior,
    photo_targets: list[Target],
    renders,
    pipeline: Pipeline | None = None,
    progress=None,
) -> dict:
    """Score every target (``renders``: an iterable of (target, image)); JSON-ready."""
    pipe = pipeline or shipped_pipeline(ch, prior)
    rows: list[dict] = []
    try:
        images: dict = {}
        for t in photo_targets:
            if t.image_key not in images:
                images = {t.image_key: D.read_rgb(t.path)}  # one photo's targets in a row
            rows.append(score_target(ch, pipe, t, images[t.image_key]))
            if progress:
                progress()
        for t, img in renders:
            rows.append(score_target(ch, pipe, t, img))
            if progress:
                progress()
    finally:
        pipe.close()
    photos = [r for r in rows if r["kind"].startswith("photo:")]
    rend = [r for r in rows if not r["kind"].startswith("photo:")]
    groups = {"photos": summary(photos)} if photos else {}
    if rend:
        groups["renders"] = summary(rend)
        hard = [r for r in rend if r["kind"] != "plain"]
        if hard:
            groups["hard_renders"] = summary(hard)
        for kind in dict.fromkeys(r["kind"] for r in rend):
            groups[f"render:{kind}"] = summary([r for r in rend if r["kind"] == kind])
    if photos and rend:
        groups["all"] = summary(rows)
    return {"effort": {"tolerance": TOLERANCE, "groups": groups, "targets": rows}}


def _pct(v) -> str:
    return "" if v is None else f"{v:g}%"


def _said(g: dict) -> str:
    if "said_unsure_pct" not in g:
        return ""
    n = g.get("corrections_when_said_unsure")
    return _pct(g["said_unsure_pct"]) + ("" if n is None else f" ({n})")


def markdown(res: dict) -> str:
    """The groups as a table (the README's and docs/detect.md's effort table)."""
    head = (
        "| group | people | corrections after detect: mean / median / <=3 | after the solve: "
        "mean / median / <=3 / <=1 / 0 | nobody / wrong person (subjects) | 3D cm: posetrace / "
        "BlazePose world | reprojection px | detect + solve s: median / p95 | top 3 checks "
        "hold | said unsure (their corrections) |"
    )
    lines = [head, "|" + "---|" * 10]
    for name, g in res["effort"]["groups"].items():
        d, s = g["after_detect"], g["after_solve"]
        three = f"{g['pa_mpjpe_cm']} / {g['blazepose_world_cm']}" if "pa_mpjpe_cm" in g else ""
        lines.append(
            f"| {name} | {g['targets']} | {d['mean']} / {d['median']:g} / {100 * d['share_le3']:.0f}% "
            f"| {s['mean']} / {s['median']:g} / {100 * s['share_le3']:.0f}% / "
            f"{100 * s['share_le1']:.0f}% / {100 * s['share_0']:.0f}% "
            f"| {g['nobody_found_pct']}% / {g['wrong_person_pct']}% ({g['subjects']}) "
            f"| {three} | {g.get('reproj_vs_labels_px', '')} "
            f"| {g['seconds']['total_median']} / {g['seconds']['total_p95']} "
            f"| {_pct(g.get('top3_hold_pct'))} "
            f"| {_said(g)} |"
        )
    return "\n".join(lines)
