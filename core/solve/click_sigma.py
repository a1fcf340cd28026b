"""What a click can mean: the search's 2D sigmas in proportion to the person's misfit.

A click says where a person's joint is in the photo, but the person's joints are not the
character's: on real frames the character's best pose of the true joints is 3.2 cm off
in 3D and reprojects 1.5-2% of the person's height from exact clicks of them (the
mismatch case of ``posetrace eval``, :mod:`core.evaluation.mismatch`). At the clicks' 2 px
a 10 px miss costs 25 per click, and the search prefers a pose of the wrong depth that
meets the clicks better to the one near the truth (``posetrace eval --diagnose``).

So a cold solve searches an energy in which a click that was given no sigma of its own
(:attr:`core.solve.constraints.Constraint.default_sigma`) is as uncertain as the misfit
the clicks show: first at a share of the person's size in the image (the longer side of
the clicks' box), then at a multiple of the root mean square of the 2D residuals of the
lowest minimum found (the character's misfit to these clicks, which a minimum
underestimates: the truth's residual is 2.4 times a minimum's, median over the honest and
the mismatch photos alike), between a fixed floor and a share cap. The answer then meets
the clicks at their own sigmas (:attr:`core.solve.solver.SolveOptions.search_answer`). A
click's own sigma (the user's, a detector's, a sketch's) is kept, except for the search's
fixed floor (``search_sigma_px``, 4 px), as before.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from core.solve.constraints import DETECT_SOURCE, Constraint, ConstraintSet, resolve_point
from core.solve.figure import on_figure_of


def _clicks(cset: ConstraintSet) -> dict[str, list[Constraint]]:
    """The enabled 2D points by camera."""
    out: dict[str, list[Constraint]] = {}
    for c in cset.enabled():
        if c.kind == "point2d":
            out.setdefault(c.camera, []).append(c)
    return out


def _scaled(c: Constraint) -> bool:
    """A click whose search sigma follows the person: no sigma of its own, not a detector's."""
    return c.kind == "point2d" and c.default_sigma and c.source != DETECT_SOURCE


def has_default_clicks(cset: ConstraintSet) -> bool:
    """Whether any enabled 2D point has no sigma of its own (and is not a detector's)."""
    return any(_scaled(c) for c in cset.enabled())


def person_size_px(cset: ConstraintSet) -> dict[str, float]:
    """Per camera, the person's size as its 2D points show it: the longer side of their
    bounding box (px; 0 for fewer than two points)."""
    out = {}
    for cam, cs in _clicks(cset).items():
        T = np.array([c.target for c in cs], dtype=float).reshape(-1, 2)
        out[cam] = float((T.max(0) - T.min(0)).max()) if len(T) > 1 else 0.0
    return out


def share_floors(cset: ConstraintSet, share: float | None) -> dict[str, float]:
    """Per camera, ``share`` of the person's size (px; empty without a share)."""
    if not share:
        return {}
    return {cam: share * size for cam, size in person_size_px(cset).items() if size > 0}


def loosened(
    cset: ConstraintSet, floor_px: float | None, floors: Mapping[str, float] | None = None
) -> ConstraintSet | None:
    """A copy of ``cset`` for the search: every enabled 2D point's sigma at least
    ``floor_px``, and a point without a sigma of its own at least its camera's entry in
    ``floors`` too; None when no point changes. A detector's points keep theirs: their
    sigmas already come from its confidence, and raising them moved the solved pose 2
    px further from the labels on the shared photos (14.2 -> 16.2 px, ``posetrace eval
    --detect``)."""
    floors = floors or {}
    raised = []
    for c in cset.enabled():
        if c.kind != "point2d" or c.source == DETECT_SOURCE:
            continue
        f = max(floor_px or 0.0, floors.get(c.camera, 0.0) if _scaled(c) else 0.0)
        if f > 0 and c.sigma_value < f:
            raised.append((c.id, f))
    if not raised:
        return None
    loose = cset.copy()
    for cid, f in raised:
        loose.update(cid, sigma=float(f))
    return loose


def residual_rms_px(cset: ConstraintSet, figure, x: np.ndarray) -> dict[str, float]:
    """Per camera, the root mean square (per axis, px) of the residuals of the 2D points
    without a sigma of their own at pose ``x`` of ``figure``."""
    from core.body import kinematics as K

    out = {}
    for cam, cs in _clicks(cset).items():
        cs = [c for c in cs if _scaled(c)]
        if not cs:
            continue
        pts = K.compile_points(figure, [resolve_point(figure, c.point, c.label) for c in cs])
        y = cset.cameras[cam].project(K.point_positions(figure, x, pts))
        d = y - np.array([c.target for c in cs], dtype=float)
        out[cam] = float(np.sqrt(np.mean(d * d)))
    return out


def misfit_floors(
    cset: ConstraintSet,
    figure,
    x: np.ndarray,
    factor: float,
    floor_px: float | None,
    share_max: float,
) -> dict[str, float]:
    """Per camera, ``factor`` times the residuals' root mean square at pose ``x``
    (:func:`residual_rms_px`), at least ``floor_px`` and at most ``share_max`` of the
    person's size."""
    sizes = person_size_px(cset)
    return {
        cam: min(max(factor * v, floor_px or 0.0), share_max * sizes.get(cam, 0.0))
        for cam, v in residual_rms_px(cset, figure, x).items()
    }


# --- the search at the misfit (``solver``: the running solve, core.solve.search.RunningSolve) ---


def search_set(cset: ConstraintSet, options) -> ConstraintSet | None:
    """The set a cold solve searches (:class:`core.solve.solver.SolveOptions`): every
    click at ``search_sigma_px`` at least, those without a sigma of their own at
    ``search_sigma_share`` of the person's size at least; None: the set itself."""
    return loosened(cset, options.search_sigma_px, share_floors(cset, options.search_sigma_share))


def pulled(cset: ConstraintSet, options) -> bool:
    """Whether a cold solve of ``cset`` searches at the misfit and pulls its answer onto
    the clicks (``search_answer`` "pull", clicks without a sigma of their own)."""
    scaled = options.search_sigma_share or options.search_sigma_misfit
    return options.search_answer == "pull" and bool(scaled) and has_default_clicks(cset)


def misfit_search(solver, cset: ConstraintSet, loose: ConstraintSet, n: int, starts):
    """A cold solve's search for ``n`` poses at the misfit (module doc): the minima of
    ``loose`` (its clicks at a share of the person's size), refined with the clicks at
    ``search_sigma_misfit`` times the lowest one's residuals and ranked by that energy,
    which each result's ``search_sigma_px`` records. Called inside the solver's running
    solve (its time cap)."""
    import time
    from dataclasses import replace

    t0 = time.perf_counter()
    o = solver.options
    res = solver.solve(loose, hypotheses=n + 2 if n > 1 else 1, starts=starts)
    hyps = res.hypotheses or [res]
    floors = share_floors(cset, o.search_sigma_share)
    if o.search_sigma_misfit:
        low = min(hyps, key=lambda r: r.energy)
        floors = misfit_floors(
            cset, low.character(solver.ch), low.x, o.search_sigma_misfit, o.search_sigma_px,
            o.search_sigma_share_max,
        )  # fmt: skip
        at = loosened(cset, o.search_sigma_px, floors) or cset
        hyps = [refined(solver, at, h) for h in hyps]
    floors = {cam: max(v, o.search_sigma_px or 0.0) for cam, v in floors.items()}
    out = [replace(h, search_sigma_px=dict(floors)) for h in hyps]
    out = solver.distinct(sorted(out, key=lambda r: r.energy), n)
    return replace(
        out[0],
        hypotheses=out if res.hypotheses else [],
        time_limited=res.time_limited or any(h.reason == "time limit" for h in out),
        seconds=time.perf_counter() - t0,
    )


def alternatives_on(solver, cset: ConstraintSet, res):
    """``res`` (a misfit search's answer, its consensus first) with the other hypotheses
    refined on ``cset`` itself, onto the clicks; ``res`` itself for any other."""
    from dataclasses import replace

    if not res.search_sigma_px or len(res.hypotheses) < 2:
        return res
    rest = [refined(solver, cset, h) for h in res.hypotheses[1:]]
    return replace(res, hypotheses=[res.hypotheses[0], *rest])


def refined(solver, cset: ConstraintSet, h):
    """Minimum ``h`` refined on ``cset`` (a warm solve on its figure), or past the running
    solve's deadline (``solver.late()``) kept as found, with ``cset``'s energy."""
    from dataclasses import replace

    if solver.late():
        energy, terms = solver.energy(cset, h.x, h.proportions)
        return replace(h, energy=energy, energies=terms, hypotheses=[], reason="time limit")
    return replace(solver.solve(on_figure_of(cset, h), x0=h.x), start=h.start)


def search_energy(solver, cset: ConstraintSet, x: np.ndarray, result) -> float:
    """The energy of pose ``x`` in the one ``result``'s minima were ranked by: the clicks
    without a sigma of their own at its ``search_sigma_px``, or ``cset``'s own."""
    at = cset
    if result.search_sigma_px:
        at = loosened(cset, solver.options.search_sigma_px, result.search_sigma_px) or cset
    return solver.energy(at, x)[0]


__all__ = [
    "alternatives_on",
    "misfit_search",
    "pulled",
    "refined",
    "search_energy",
    "search_set",
    "has_default_clicks",
    "loosened",
    "misfit_floors",
    "person_size_px",
    "residual_rms_px",
    "share_floors",
]
