"""The search for a constraint set's minima: cold starts, successive halving, depth
flips, hypotheses, the fit of proportions, and the consensus first answer.

Cold: every start of :mod:`core.solve.starts` is scored, the best ``candidates`` are
refined (a search for several hypotheses gives every start ``probe_iterations`` LM
iterations and refines only the lowest distinct ``probe_keep_hypotheses``: successive
halving). Warm: the given pose (dragging). ``hypotheses=n`` also refines the
depth-flipped limbs of the best minimum (each a short pull of the limb to its mirrored
place, ``flip_pull_iterations``, a short release, and only the ``flip_keep`` lowest go
on) and returns the n best distinct local minima by energy. The search's refines stop
at a looser relative energy decrease (``search_tol_energy``); the poses it keeps are
refined to ``tol_energy``. A cold solve searches with the 2D points' sigmas raised to
``search_sigma_px`` and refines each minimum on the set itself; clicks without a sigma
of their own are searched at the person's misfit instead (:mod:`core.solve.click_sigma`). With Fit proportions a
cold solve runs twice: first on the preset's figure to find the figure (probed starts,
the lowest one refined and its proportions fitted), then the whole search on the
fitted figure, whose hypotheses are refined with their scales; the lower energy wins.

Every step gets the solve's :class:`core.solve.run.RunContext` (one deadline for the
whole search, one list of warnings) passed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from core.body import kinematics as K
from core.body.proportions import ScaleFit
from core.errors import ConstraintError
from core.limits import MAX_COORDINATE
from core.solve import click_sigma as CS
from core.solve.consensus import consensus
from core.solve.constraints import ConstraintSet
from core.solve.energy import Variables
from core.solve.figure import Figure, on_figure_of
from core.solve.options import SolveOptions, SolveResult
from core.solve.problem import Problem
from core.solve.refine import refine
from core.solve.run import RunContext, now
from core.solve.starts import cold_starts, depth_flip_targets, energy_key, query_points

#: Share of the time left that the search on the loosened set may use; the rest
#: refines its minima on the set itself.
LOOSE_SHARE = 0.9
#: Sigma (m) of the guides pulling a limb to its depth-flipped place.
FLIP_GUIDE_SIGMA = 0.01


def solve(
    fig: Figure,
    cset: ConstraintSet,
    x0: np.ndarray | None,
    hypotheses: int,
    starts: Sequence[np.ndarray] | None,
    options: SolveOptions,
) -> SolveResult:
    """A whole solve (:meth:`core.solve.solver.Solver.solve`) on figure ``fig`` (the
    set's proportions' figure): its own run context, capped at ``options.max_seconds``."""
    own, fig = fig, fig.of(cset.proportions)
    loose = CS.search_set(cset, options) if x0 is None else None
    ctx = RunContext.start(options)
    if loose is not None and CS.pulled(cset, options):
        res = CS.misfit_search(RunningSolve(own, ctx), cset, loose, hypotheses, starts)
    elif loose is not None:
        res = _search_loose(fig, cset, loose, hypotheses, starts, ctx)
    else:
        res = _solve_fit(fig, cset, x0, hypotheses, starts, ctx)
    if x0 is None and (hypotheses > 1 or res.search_sigma_px):
        res = consensus(fig, cset, res, ctx, _warm_solve)
        res = CS.alternatives_on(RunningSolve(own, ctx), cset, res)
    res.warnings = list(ctx.warnings)
    return res


class RunningSolve:
    """The running solve as :mod:`core.solve.click_sigma` sees a solver: its solves are
    warm or cold solves within this one's deadline (no search of their own)."""

    def __init__(self, own: Figure, ctx: RunContext):
        self.own, self.ctx = own, ctx
        self.ch, self.options = own.ch, ctx.options

    def solve(self, cset, x0=None, hypotheses: int = 1, starts=None) -> SolveResult:
        """A warm solve from ``x0``; cold (the search), with :data:`LOOSE_SHARE` of the
        time left, the rest for refining its minima."""
        ctx = self.ctx
        if x0 is None:
            t0 = now()
            ctx = ctx.until(t0 + LOOSE_SHARE * (ctx.deadline - t0))
        return solve_within(self.own, cset, x0, hypotheses, starts, ctx)

    def energy(self, cset, x, proportions=None) -> tuple[float, dict[str, float]]:
        return self.own.energy(cset, x, self.options, proportions)

    def late(self) -> bool:
        """Past the running solve's deadline."""
        return self.ctx.late()

    def distinct(self, results: list[SolveResult], n: int) -> list[SolveResult]:
        """The first ``n`` distinct poses of ``results`` (:func:`distinct`)."""
        return distinct(self.own, results, n, self.options)


def solve_within(
    fig: Figure,
    cset: ConstraintSet,
    x0: np.ndarray | None,
    hypotheses: int,
    starts: Sequence[np.ndarray] | None,
    ctx: RunContext,
) -> SolveResult:
    """A solve inside a running one (its deadline and warnings): no loosened search,
    no consensus."""
    res = _solve_fit(fig.of(cset.proportions), cset, x0, hypotheses, starts, ctx)
    res.warnings = list(ctx.warnings)
    return res


def _warm_solve(fig: Figure, cset: ConstraintSet, x0: np.ndarray, ctx: RunContext) -> SolveResult:
    return solve_within(fig, cset, x0, 1, None, ctx)


def _search_loose(fig, cset, loose, hypotheses, starts, ctx: RunContext) -> SolveResult:
    """The search on ``loose`` (the 2D points' sigmas raised), each of its minima then
    refined on ``cset`` itself (a warm solve; with Fit proportions from the minimum's
    own figure), ranked by ``cset``'s energy. Within the running solve's time cap:
    past it, a minimum is kept as found, with ``cset``'s energy."""
    t0 = now()
    # (for several, two more minima than asked: refined on cset, some of them become
    # the same)
    res = solve_within(
        fig,
        loose,
        None,
        hypotheses + 2 if hypotheses > 1 else 1,
        starts,
        ctx.until(t0 + LOOSE_SHARE * (ctx.deadline - t0)),
    )
    out, limited = [], res.time_limited
    for h in res.hypotheses or [res]:
        if ctx.late():
            energy, terms = fig.energy(cset, h.x, ctx.options, h.proportions)
            out.append(replace(h, energy=energy, energies=terms, hypotheses=[]))
            limited = True
            continue
        r = solve_within(fig, on_figure_of(cset, h), h.x, 1, None, ctx)
        out.append(replace(r, start=h.start))
        limited = limited or r.reason == "time limit"
    out = distinct(fig, sorted(out, key=lambda r: r.energy), hypotheses, ctx.options)
    return replace(
        out[0],
        hypotheses=out if res.hypotheses else [],
        time_limited=limited,
        seconds=now() - t0,
    )


def _solve_fit(fig: Figure, cset, x0, hypotheses, starts, ctx: RunContext) -> SolveResult:
    """The search on ``fig``; with Fit proportions, its minima refined with their
    scales and (cold, ``refit_search``) the search again on the fitted figure."""
    opt = ctx.options
    fit = fig.fit_block(cset, opt)
    twice = fit is not None and x0 is None and opt.refit_search
    first = 1 if twice and not opt.first_pass_flips else hypotheses
    probe = (opt.probe_iterations, opt.probe_keep)
    res = _solve(
        fig, cset, x0, first, starts, probe if first < hypotheses else _probe(hypotheses, opt), ctx
    )
    if fit is None:
        if x0 is None or hypotheses > 1:  # (a fit refines them anyway)
            res = _polish(fig, fig.problem(cset, opt), cset, res, ctx)
        return res
    pb = fig.problem(cset, opt)
    t0 = now() - res.seconds
    fixed = res  # the first pass' pose on the preset's figure
    res = _fitted(fig, pb, cset, res, fit, ctx, loose=first < hypotheses)
    if x0 is None and opt.refit_search and not ctx.late():
        # cold: the starts were aligned on the preset's figure; search again on the
        # fitted one (its starts align better), refit, keep the lower energy
        sub = fig.of(res.proportions)
        again = _solve(sub, cset, None, hypotheses, starts, _probe(hypotheses, opt), ctx)
        again = _fitted(sub, sub.problem(cset, opt), cset, again, sub.fit_block(cset, opt), ctx)
        if again.energy < res.energy:
            res = replace(again, time_limited=again.time_limited or res.time_limited)
        elif first < hypotheses:  # the first pass' pose, the second's alternatives
            if not ctx.late():  # its fit to tol_energy (it was only a guide)
                res = _fitted(fig, pb, cset, fixed, fit, ctx)
            hyps = distinct(fig, [res] + (again.hypotheses or [again]), hypotheses, opt)
            res = replace(res, hypotheses=hyps, time_limited=again.time_limited)
    elif x0 is None and opt.refit_search:
        res.time_limited = True
    res.seconds = now() - t0
    return res


def _probe(hypotheses: int, opt: SolveOptions) -> tuple[int, int] | None:
    """Successive halving of a search for ``hypotheses`` > 1 poses (None: for one)."""
    if hypotheses < 2:
        return None
    return opt.probe_iterations, opt.probe_keep_hypotheses


def _variables(fig: Figure) -> Variables:
    return Variables(fig.ch, fig.prior.subspace)


def _polish(fig: Figure, pb: Problem, cset, res: SolveResult, ctx: RunContext) -> SolveResult:
    """The search's pose(s) refined to ``tol_energy`` (fixed proportions), unless the
    running solve is past its deadline."""
    opt = ctx.options
    if opt.search_tol_energy <= opt.tol_energy or not fig.prior.has_density:
        return res
    start = now()
    if start > ctx.deadline:
        return res
    v = _variables(fig)
    hyps = res.hypotheses or [res]
    out = sorted(
        (refine(fig, pb, cset, v, h.x, h.start, ctx) for h in hyps), key=lambda r: r.energy
    )
    return replace(
        out[0],
        hypotheses=out if res.hypotheses else [],
        time_limited=res.time_limited or any(r.reason == "time limit" for r in out),
        seconds=res.seconds + now() - start,
    )


def _fitted(
    fig: Figure, pb: Problem, cset, res: SolveResult, fit: ScaleFit, ctx: RunContext, loose=False
) -> SolveResult:
    """Refine the pose(s) found with fixed proportions together with the scales: the
    first to ``tol_energy``, the alternatives (and all with ``loose``) to the search's
    ``search_tol_energy``."""
    v = Variables(fig.ch, None, fit)
    hyps = res.hypotheses or [res]
    srch = ctx.searching(fig.prior.has_density)
    out = sorted(
        (
            refine(fig, pb, cset, v, h.x, h.start, srch if loose or i else ctx)
            for i, h in enumerate(hyps)
        ),
        key=lambda r: r.energy,
    )
    limited = res.time_limited or any(r.reason == "time limit" for r in out)
    return replace(out[0], hypotheses=out if res.hypotheses else [], time_limited=limited)


def _solve(fig: Figure, cset, x0, hypotheses, starts, probe, ctx: RunContext) -> SolveResult:
    """The search on one figure with fixed proportions, warm from ``x0`` or cold.
    ``probe``: (iterations, keep) for successive halving of the cold starts."""
    t0 = now()
    opt = ctx.options
    if len(cset.enabled()) == 0:
        raise ConstraintError("the constraint set is empty: add at least one constraint")
    if hypotheses < 1:
        raise ConstraintError(f"hypotheses must be >= 1, got {hypotheses}")
    pb = fig.problem(cset, opt)
    model = fig.prior.model
    if hasattr(model, "prepare"):  # query-time models (LPCA)
        if x0 is not None:
            est = np.asarray(x0, dtype=float)
        else:
            est = cold_starts(fig, pb, cset, starts, ctx)[0][1]
        model.prepare(*query_points(fig.ch, cset), est)
    v = _variables(fig)
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (fig.ch.n_pose,) or not np.all(np.isfinite(x0)):
            raise ConstraintError(f"start pose must be {fig.ch.n_pose} finite numbers")
        res = refine(fig, pb, cset, v, fig.clip(x0, opt), "warm", ctx)
        if not math.isfinite(res.energy):
            raise fig.nonfinite(pb, cset, res.x)
        limited = res.reason == "time limit"
        if hypotheses > 1:
            hyps, cut = _hypotheses(fig, pb, cset, v, [res], hypotheses, ctx)
            limited = limited or cut
            res = replace(hyps[0], hypotheses=hyps)
        res.seconds = now() - t0
        res.time_limited = limited
        return res
    results, limited = _refine_starts(fig, pb, cset, v, hypotheses, starts, probe, ctx)
    finite = [r for r in results if math.isfinite(r.energy)]
    if not finite:
        raise fig.nonfinite(pb, cset, results[0].x)
    results = sorted(finite, key=lambda r: r.energy)
    if hypotheses > 1:
        hyps, cut = _hypotheses(fig, pb, cset, v, results, hypotheses, ctx)
        limited = limited or cut
        best = replace(hyps[0], hypotheses=hyps)
    else:
        best = results[0]
    best.seconds = now() - t0
    best.time_limited = limited
    return best


def _refine_starts(fig, pb, cset, v, hypotheses, starts, probe, ctx: RunContext):
    """The cold starts refined (the best ``candidates``, or ``2 hypotheses``; with a
    ``probe``, successive halving), and whether the deadline cut them short. A set
    with robust losses refines each start under least squares first (graduated)."""
    opt = ctx.options
    cands = cold_starts(fig, pb, cset, starts, ctx)
    n_refine = max(opt.candidates, 2 * hypotheses) if hypotheses > 1 else opt.candidates
    results = []
    planned = cands[:n_refine]
    l2 = pb.without_robust() if opt.robust_from_l2 else None
    tried, cut_short = 0, False
    srch = ctx.searching(fig.prior.has_density)  # _solve_fit polishes what is kept
    if probe is not None and probe[0] > 0 and len(planned) > probe[1]:
        # successive halving: a few iterations for every start, the lowest go on
        prober = ctx.capped(probe[0], fig.prior.has_density)
        probed = []
        for name, x in planned:
            if tried and ctx.late():
                break
            tried += 1
            probed.append(refine(fig, l2 if l2 is not None else pb, cset, v, x, name, prober))
        probed.sort(key=lambda r: energy_key(r.energy))
        planned = planned[:tried]
        for r in distinct(fig, probed, probe[1], opt):
            if results and ctx.late():  # (each refine would stop at once)
                cut_short = True
                break
            x = r.x
            if l2 is not None:
                x = refine(fig, l2, cset, v, x, r.start, srch).x
            results.append(refine(fig, pb, cset, v, x, r.start, srch))
    else:
        for name, x in planned:
            if tried and ctx.late():
                break
            tried += 1
            if l2 is not None:  # graduated: the least-squares basin first, then robust
                x = refine(fig, l2, cset, v, x, name, srch).x
            results.append(refine(fig, pb, cset, v, x, name, srch))
    limited = cut_short or tried < len(planned) or any(r.reason == "time limit" for r in results)
    return results, limited


def _hypotheses(fig: Figure, pb, cset, v, results, n, ctx: RunContext):
    """Distinct local minima, best first (refined starts plus depth-flipped limbs),
    and whether the time cap stopped the flip search early."""
    opt = ctx.options
    dense = fig.prior.has_density
    pool = list(results)
    cut = False
    best = min(pool, key=lambda r: r.energy)
    puller = ctx.capped(opt.flip_pull_iterations, dense)
    fp = opt.flip_probe_iterations
    searcher = ctx.searching(dense)
    releaser = ctx.capped(fp, dense) if fp > 0 else searcher
    flips: list[SolveResult] = []
    for name, targets in depth_flip_targets(fig.ch, cset, best.x):
        if ctx.late():
            cut = True
            break
        # pull the limb to its mirrored place (user constraints + guides), let go
        if not all(np.all(np.abs(p) <= MAX_COORDINATE) for p in targets.values()):
            continue  # a limb out of any valid range (a far 3D target)
        gpb = pb.with_guides(targets, FLIP_GUIDE_SIGMA)
        pulled = refine(fig, gpb, cset, v, best.x, name, puller)
        flips.append(refine(fig, pb, cset, v, pulled.x, name, releaser))
    if fp > 0:  # prune the flips far above the best, refine the rest
        flips = sorted(flips, key=lambda r: energy_key(r.energy))[: opt.flip_keep]
        flips = [refine(fig, pb, cset, v, r.x, r.start, searcher) for r in flips]
    pool += flips
    pool = sorted((r for r in pool if math.isfinite(r.energy)), key=lambda r: r.energy)
    return distinct(fig, pool, n, opt), cut


def distinct(
    fig: Figure, results: list[SolveResult], n: int, options: SolveOptions
) -> list[SolveResult]:
    """The first ``n`` of ``results`` (in their order) that are distinct poses on
    ``fig``: each more than ``distinct_mpjpe`` from every one chosen before it."""
    chosen: list[SolveResult] = []
    Ps = []
    for r in results:
        P = K.joint_positions(fig.ch, r.x)
        if all(np.mean(np.linalg.norm(P - Q, axis=1)) > options.distinct_mpjpe for Q in Ps):
            chosen.append(r)
            Ps.append(P)
        if len(chosen) == n:
            break
    return chosen
