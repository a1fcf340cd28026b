"""One start refined to its local minimum, by the options' backend: the bounded
Levenberg-Marquardt of :mod:`core.solve.lm` ("lm") or ``scipy.optimize.least_squares``
("scipy", the reference it is benchmarked against)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from core.solve.constraints import ConstraintSet
from core.solve.energy import Objective, Variables
from core.solve.lm import Outcome, minimise
from core.solve.options import SolveResult
from core.solve.problem import Problem
from core.solve.run import NUMERICAL_ERRORS, RunContext, now

if TYPE_CHECKING:
    from core.solve.figure import Figure


def refine(
    fig: Figure,
    pb: Problem,
    cset: ConstraintSet,
    variables: Variables,
    x0: np.ndarray,
    start: str,
    ctx: RunContext,
) -> SolveResult:
    """The local minimum from ``x0`` (named ``start``) of ``pb``'s energy on figure
    ``fig``, within ``ctx``'s deadline and stopping rule; its energy is ``cset``'s."""
    if ctx.options.backend == "scipy":
        return _least_squares(fig, pb, cset, variables, x0, start, ctx)
    opt = ctx.options
    t0 = now()
    bounded = opt.respect_limits and variables.subspace is None
    out = minimise(
        Objective(pb, variables, fig.prior, cset.prior_weight),
        variables.from_full(x0),
        variables.bounds() if bounded else None,
        max_iterations=ctx.max_iterations,
        tol_energy=ctx.tol_energy,
        tol_step=opt.tol_step,
        limit=min(t0 + opt.max_seconds, ctx.deadline),  # this refine's cap, within the solve's
        warn=ctx.warn,
    )
    return result(fig, cset, variables, out, start, t0, ctx)


def result(
    fig: Figure,
    cset: ConstraintSet,
    variables: Variables,
    out: Outcome,
    start: str,
    t0: float,
    ctx: RunContext,
) -> SolveResult:
    """Where a refine from ``start`` (begun at ``t0``) stopped, as a result with
    ``cset``'s energy on its figure (the fitted one when ``variables`` fit the
    proportions)."""
    x = variables.to_full(out.y)
    p = fig.proportions_for(cset)
    if variables.fit is not None:  # the pose on the fitted figure
        p = variables.fit.proportions_at(out.y[fig.ch.n_pose :])
    E, terms = fig.energy(cset, x, ctx.options, p)
    return SolveResult(
        proportions=p,
        x=x,
        energy=E,
        energies=terms,
        iterations=out.iterations,
        seconds=now() - t0,
        converged=out.converged,
        reason=out.reason,
        start=start,
    )


def _least_squares(fig, pb, cset, param: Variables, x0, start, ctx: RunContext) -> SolveResult:
    """The same energy through scipy.optimize.least_squares (trf, bounds): residuals
    [r; sqrt(w (E_prior - c))] with c the prior's lower bound, so that the sum of
    squares is the energy minus the constant w c."""
    from scipy.optimize import least_squares

    opt = ctx.options
    t0 = now()
    w = cset.prior_weight
    use_prior = fig.prior.has_density and w > 0
    c = float(getattr(fig.prior.model, "energy_lower_bound_", 0.0)) if use_prior else 0.0
    bounded = opt.respect_limits and param.subspace is None
    lo = np.concatenate([np.full(6, -np.inf), fig.ch.lower]) if bounded else -np.inf
    hi = np.concatenate([np.full(6, np.inf), fig.ch.upper]) if bounded else np.inf
    cache: dict = {}

    def parts(y):
        key = y.tobytes()
        if key not in cache:
            cache.clear()
            x = param.to_full(y)
            r, Jx = pb.residuals(x)
            J = param.chain(Jx)
            if use_prior:
                Ep, gp, _ = fig.prior.grad_hess(x)
                s = math.sqrt(max(w * (Ep - c), 1e-300))
                r = np.concatenate([r, [s]])
                J = np.vstack([J, (w * param.gradient(gp) / (2.0 * s))[None]])
            cache[key] = (r, J)
        return cache[key]

    y0 = param.from_full(x0)
    if bounded:
        y0 = np.clip(y0, lo + 1e-12, hi - 1e-12)
    try:
        sol = least_squares(
            lambda y: parts(y)[0],
            y0,
            jac=lambda y: parts(y)[1],
            bounds=(lo, hi),
            method="trf",
            x_scale="jac",
            max_nfev=ctx.max_iterations,
            ftol=1e-10,
            xtol=1e-10,
            gtol=1e-10,
        )
    except (ValueError, *NUMERICAL_ERRORS) as exc:  # non-finite residuals, singular
        ctx.warn(f"scipy's least_squares failed ({exc}); the start pose is returned")
        failed = Outcome(y0, 0, False, "numerical failure")
        return result(fig, cset, param, failed, start, t0, ctx)
    out = Outcome(sol.x, int(sol.nfev), sol.status > 0, sol.message)
    return result(fig, cset, param, out, start, t0, ctx)
