"""``posetrace eval --diagnose``: is the energy's lowest minimum near the truth?

For each photo case (:mod:`core.evaluation.photo`, :mod:`core.evaluation.mismatch`):

* **the truth**: the character's most natural pose of the true joints (fitted to them in
  3D under the prior, :func:`core.evaluation.photo.floor_fit`), placed in the solver's
  camera (its root fitted to the clicks with the joints held): its energy, its distance
  to the clicks (px), its error (cm), beside the floor (the same fit without the prior);
* **the warm-from-truth minimum**: the solve started there (as a drag would, no search):
  the minimum of the energy nearest the truth, its energy and error;
* **the chosen minimum**: the thorough search's lowest-energy minimum (``posetrace solve``'s:
  what its first answer, the consensus, is pulled from), its energy and error, and the
  first answer's error.

Energies are those the search ranks its minima by: with clicks that have no sigma of
their own, at the search's sigmas (:mod:`core.solve.click_sigma`,
:attr:`core.solve.solver.SolveResult.search_sigma_px`), else at the clicks' own; the warm
solve minimises the same energy.

When the chosen minimum is another minimum than the warm one (their joints more than
:attr:`core.solve.solver.SolveOptions.distinct_mpjpe` apart on average) and its energy is at
or below the warm one's, the energy prefers a pose away from the truth to the one near it
(``"prefers_other"``); when its energy is above, the search missed the lower minimum near
the truth (``"search_missed"``). ``"chosen_at_or_below_warm"`` is the plain comparison
(true also when both are the same minimum).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import LABELLED_JOINTS, MOCAP_PHOTO_POINTS, Character
from core.evaluation.photo import DEFAULT, HonestConfig, PhotoCase, clicks, floor_fit, score_cm
from core.solve.click_sigma import loosened
from core.solve.constraints import ConstraintSet, Point2D
from core.solve.solver import SolveOptions, Solver

#: relative energy tolerance of "at or below" (the minima are refined to 1e-9)
ENERGY_RTOL = 1e-6


def exact_pixels(case: PhotoCase) -> np.ndarray:
    """The true joints' exact projections in the true camera (14, 2)."""
    exact = getattr(case, "exact", None)
    return exact if exact is not None else case.true_camera.project(case.truth)


def placed(
    ch: Character, case: PhotoCase, x: np.ndarray, names: Sequence[str], targets: np.ndarray
) -> tuple[np.ndarray, float]:
    """Pose ``x`` with its root fitted to 2D ``targets`` of body points ``names`` in the
    solver's camera (the joints held), and its mean distance to them (px)."""
    cs = ConstraintSet(ch, cameras={"photo": case.camera})
    for n, t in zip(names, targets, strict=True):
        cs.add(Point2D(point=n, target=tuple(map(float, t)), camera="photo"))
    sv = Solver(ch, None)
    xa = sv.align_root(sv.problem(cs), cs, np.asarray(x, dtype=float))
    y = case.camera.project(K.point_positions(ch, xa, K.compile_points(ch, list(names))))
    return xa, float(np.linalg.norm(y - targets, axis=1).mean())


def person_height_px(case: PhotoCase) -> float:
    """The person's size in the image: the longer side of the true joints' box (px)."""
    e = exact_pixels(case)
    return float((e.max(0) - e.min(0)).max())


def true_pose(ch: Character, cases: Sequence[PhotoCase], cfg: HonestConfig = DEFAULT) -> dict:
    """The floor (the character's best pose of the true joints, cm) and that pose's
    reprojection in the solver's camera: from the case's clicks (the clicked landmarks,
    its root fitted to them) and from exact projections of the true joints (the
    character's joint centres, root fitted to those: the real frames' condition of the
    issue); both also as a share of the person's size in the image."""
    fl, rc, rx, h = [], [], [], []
    names = LABELLED_JOINTS if cfg.clicks == "labelled" else MOCAP_PHOTO_POINTS
    for c in cases:
        x, _, e = floor_fit(ch, c)
        fl.append(e)
        rc.append(placed(ch, c, x, names, c.clicks)[1])
        rx.append(placed(ch, c, x, MOCAP_PHOTO_POINTS, exact_pixels(c))[1])
        h.append(person_height_px(c))
    h_ = np.asarray(h)

    def r(v, nd=3):
        return round(float(v), nd)

    return {
        "floor_cm": r(np.mean(fl)),
        "floor_median_cm": r(np.median(fl)),
        "reprojection_px": r(np.mean(rc)),
        "reprojection_exact_px": r(np.mean(rx)),
        "reprojection_share_of_height": r(np.mean(np.asarray(rc) / h_), 4),
        "reprojection_exact_share_of_height": r(np.mean(np.asarray(rx) / h_), 4),
        "person_height_px": r(np.mean(h_), 1),
        "how": "the character fitted to the true joints in 3D (the floor's pose), its root "
        "fitted in the solver's camera to the clicks / to exact projections of the true "
        "joints (mean distance over the 14 points, px; share: over the longer side of the "
        "true joints' box in the image)",
    }


def _same_minimum(ch: Character, a, b, options: SolveOptions) -> bool:
    Pa = K.joint_positions(a.character(ch), a.x)
    Pb = K.joint_positions(b.character(ch), b.x)
    return float(np.linalg.norm(Pa - Pb, axis=1).mean()) <= options.distinct_mpjpe


def diagnose_case(
    ch: Character,
    case: PhotoCase,
    solver: Solver,
    hypotheses: int = 3,
    cfg: HonestConfig = DEFAULT,
    prior_weight: float = 1.0,
) -> dict:
    """One case's row (module doc). ``solver``: the thorough search's."""
    names = LABELLED_JOINTS if cfg.clicks == "labelled" else MOCAP_PHOTO_POINTS
    cs = clicks(ch, case, cfg, prior_weight)
    t0 = time.perf_counter()
    res = solver.solve(cs, hypotheses=hypotheses)
    ms = (time.perf_counter() - t0) * 1e3
    first = (res.hypotheses or [res])[0]
    chosen = first.lowest
    # the energy the search ranked its minima by (the clicks at its sigmas, when it
    # took them so: core.solve.click_sigma); the truth and the warm solve in it too
    floors = chosen.search_sigma_px
    ranked = cs
    if floors:
        ranked = loosened(cs, solver.options.search_sigma_px, floors) or cs
    floor = floor_fit(ch, case)[2]
    xf, _, e_f = floor_fit(ch, case, prior=solver.prior)
    xt, rp_t = placed(ch, case, xf, names, case.clicks)
    e_t, _ = solver.energy(ranked, xt)
    warm = solver.solve(ranked, x0=xt)

    def reproj(r) -> float:
        fig = r.character(ch)
        y = case.camera.project(K.point_positions(fig, r.x, K.compile_points(fig, list(names))))
        return round(float(np.linalg.norm(y - case.clicks, axis=1).mean()), 2)

    below = chosen.energy <= warm.energy + ENERGY_RTOL * max(1.0, abs(warm.energy))
    same = _same_minimum(ch, chosen, warm, solver.options)
    return {
        "subject": case.subject,
        "truth": {
            "energy": round(e_t, 2),
            "reprojection_px": round(rp_t, 2),
            "error_cm": round(e_f, 3),
            "floor_cm": round(floor, 3),
        },
        "warm": {
            "energy": round(warm.energy, 2),
            "error_cm": round(score_cm(warm.character(ch), warm.x, case), 3),
            "reprojection_px": reproj(warm),
        },
        "chosen": {
            "energy": round(chosen.energy, 2),
            "error_cm": round(score_cm(chosen.character(ch), chosen.x, case), 3),
            "reprojection_px": reproj(chosen),
        },
        "first_cm": round(score_cm(first.character(ch), first.x, case), 3),
        "search_sigma_px": None if not floors else round(max(floors.values()), 2),
        "search_ms": round(ms, 1),
        "chosen_at_or_below_warm": bool(below),
        "same_minimum": bool(same),
        "prefers_other": bool(below and not same),
        "search_missed": bool(not below and not same),
    }


def summary(rows: Sequence[dict]) -> dict:
    """Shares and means over the rows of :func:`diagnose_case`."""
    n = max(1, len(rows))

    def share(k: str) -> float:
        return round(sum(bool(r[k]) for r in rows) / n, 4)

    def mean(a: str, b: str | None = None, f=np.mean) -> float:
        v = [r[a] if b is None else r[a][b] for r in rows]
        return round(float(f(v)), 3)

    return {
        "n": len(rows),
        "chosen_at_or_below_warm": share("chosen_at_or_below_warm"),
        "prefers_other": share("prefers_other"),
        "same_minimum": share("same_minimum"),
        "search_missed": share("search_missed"),
        "truth_error_cm": mean("truth", "error_cm"),
        "floor_cm": mean("truth", "floor_cm"),
        "truth_reprojection_px": mean("truth", "reprojection_px"),
        "truth_energy_median": mean("truth", "energy", f=np.median),
        "warm_error_cm": mean("warm", "error_cm"),
        "warm_energy_median": mean("warm", "energy", f=np.median),
        "chosen_error_cm": mean("chosen", "error_cm"),
        "chosen_energy_median": mean("chosen", "energy", f=np.median),
        "first_cm": mean("first_cm"),
        "search_sigma_px_median": (
            round(float(np.median(sig)), 2)
            if (sig := [r["search_sigma_px"] for r in rows if r["search_sigma_px"]])
            else None
        ),
    }


def diagnose(
    ch: Character,
    cases: Sequence[PhotoCase],
    prior,
    options: SolveOptions,
    hypotheses: int = 3,
    cfg: HonestConfig = DEFAULT,
    prior_weight: float = 1.0,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Every case's row and the summary (module doc)."""
    solver = Solver(ch, prior, options)
    rows = []
    for i, c in enumerate(cases):
        rows.append(diagnose_case(ch, c, solver, hypotheses, cfg, prior_weight))
        if log and (i + 1) % 10 == 0:
            s = summary(rows)
            log(
                f"  {i + 1}/{len(cases)}: prefers another minimum {s['prefers_other']:.0%}, "
                f"warm {s['warm_error_cm']} cm, chosen {s['chosen_error_cm']} cm"
            )
    return {"summary": summary(rows), "poses": rows}


def table(d: dict) -> str:
    """A diagnosis as a markdown table (one row per pose) and its summary line."""
    lines = [
        "| pose | subject | truth E | truth px | truth cm | warm E | warm cm | chosen E | "
        "chosen cm | first cm | search sigma px | chosen E <= warm E | same minimum |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(d["poses"]):
        t, w, c = r["truth"], r["warm"], r["chosen"]
        lines.append(
            f"| {i} | {r['subject']} | {t['energy']} | {t['reprojection_px']} | {t['error_cm']} "
            f"| {w['energy']} | {w['error_cm']} | {c['energy']} | {c['error_cm']} | "
            f"{r['first_cm']} | {r['search_sigma_px'] or ''} | "
            f"{'yes' if r['chosen_at_or_below_warm'] else 'no'} | "
            f"{'yes' if r['same_minimum'] else 'no'} |"
        )
    s = d["summary"]
    lines.append("")
    lines.append(
        f"{s['n']} poses: the chosen minimum at or below the warm-from-truth one in "
        f"{s['chosen_at_or_below_warm']:.0%} (another minimum: {s['prefers_other']:.0%}, the "
        f"same: {s['same_minimum']:.0%}); the search missed a lower minimum in "
        f"{s['search_missed']:.0%}. Errors: floor {s['floor_cm']}, truth (its natural pose) "
        f"{s['truth_error_cm']}, warm "
        f"{s['warm_error_cm']}, chosen {s['chosen_error_cm']}, first {s['first_cm']} cm."
    )
    return "\n".join(lines)


__all__ = [
    "ENERGY_RTOL",
    "diagnose",
    "diagnose_case",
    "exact_pixels",
    "person_height_px",
    "placed",
    "summary",
    "table",
    "true_pose",
]
