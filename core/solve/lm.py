"""Bounded Levenberg-Marquardt on an :class:`core.solve.energy.Objective`.

Hand-written: it measured faster than ``scipy.optimize.least_squares`` at equal energy
(``posetrace bench solve --backend both``). Each iteration takes the damped
Gauss-Newton step ``(H + lam diag(H)) dy = -g`` (Cholesky) on the free variables,
projected onto the bounds, and accepts it only where the real energy drops; the
damping follows Nielsen's rule (shrinks with the gain ratio on success, grows
geometrically on failure). Bounds: a variable at a bound whose gradient points
outwards is held (active set). Numerical failures (singular systems, non-finite
derivatives) end the run at the best finite point so far, with a warning.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.solve.energy import Objective
from core.solve.kernels import KERNELS
from core.solve.run import NUMERICAL_ERRORS, now

#: (lower, upper) bounds of the variables, or None: unbounded
Bounds = tuple[np.ndarray, np.ndarray] | None

_AT_BOUND = 1e-12  # a variable this close to a bound is at it
_GRADIENT_TOL = 1e-10  # a free gradient this small is a minimum
_MAX_DAMPING = 1e12  # damping beyond this: no step lowers the energy


@dataclass(frozen=True, slots=True)
class Outcome:
    """Where a run stopped: the variables, iterations done, and why."""

    y: np.ndarray
    iterations: int
    converged: bool
    reason: str


@dataclass(slots=True)
class Damping:
    """The damping ``lam`` and its growth factor ``nu`` (Nielsen 1999), kept across the
    iterations of one run."""

    lam: float = 1e-4
    nu: float = 2.0

    def after_gain(self, rho: float) -> None:
        """An accepted step with gain ratio ``rho`` (actual over predicted decrease)."""
        self.lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        self.nu = 2.0

    def after_rejection(self) -> None:
        self.lam *= self.nu
        self.nu *= 2.0

    def after_singular(self) -> None:
        self.lam *= 10.0

    @property
    def exhausted(self) -> bool:
        return self.lam > _MAX_DAMPING


@dataclass(frozen=True, slots=True)
class _Step:
    """An accepted step (``y`` the new point, ``dy`` the step taken), or a failure
    (``y`` None) with its reason."""

    y: np.ndarray | None
    dy: np.ndarray | None = None
    energy: float = math.nan
    derivatives: tuple | None = None
    reason: str = ""
    converged: bool = False


def project(y: np.ndarray, bounds: Bounds) -> np.ndarray:
    """``y`` clipped to the bounds."""
    return y if bounds is None else np.clip(y, bounds[0], bounds[1])


def free_variables(y: np.ndarray, g: np.ndarray, bounds: Bounds) -> np.ndarray:
    """Mask of the variables a step may move: all but those at a bound whose gradient
    points outwards."""
    if bounds is None:
        return np.ones(len(y), dtype=bool)
    lo, hi = bounds
    at_lo = (y <= lo + _AT_BOUND) & (g > 0)
    at_hi = (y >= hi - _AT_BOUND) & (g < 0)
    return ~(at_lo | at_hi)


def damping_scale(H: np.ndarray) -> np.ndarray:
    """The diagonal the damping scales (Marquardt's ``diag(H)``), floored so a variable
    without curvature is still damped."""
    diag = np.diag(H).copy()
    return np.maximum(diag, 1e-9 * max(1.0, float(diag.max(initial=1.0))))


def damped_step(H: np.ndarray, g: np.ndarray, lam: float, diag: np.ndarray) -> np.ndarray:
    """``-(H + lam diag) \\ g`` by Cholesky; LinAlgError where the damped matrix is not
    positive definite."""
    A = np.array(H, dtype=float, order="C")
    A.flat[:: len(diag) + 1] += lam * diag
    x = np.empty(len(diag))
    if KERNELS.cholesky_solve(A, np.ascontiguousarray(g, dtype=float), x) != 0:
        raise np.linalg.LinAlgError("the damped normal matrix is not positive definite")
    return -x


def _finite(E, g, H) -> bool:
    return math.isfinite(E) and bool(np.all(np.isfinite(g))) and bool(np.all(np.isfinite(H)))


def derivatives_at(objective: Objective, y: np.ndarray, warn: Callable[[str], None]):
    """E, g, H at y, or None where they are not finite (with a warning)."""
    try:
        with np.errstate(all="ignore"):  # checked for finite values below
            E, g, H = objective.derivatives(y)
    except NUMERICAL_ERRORS as exc:
        warn(f"the energy's derivatives failed ({type(exc).__name__}: {exc})")
        return None
    if not _finite(E, g, H):
        warn(
            "the energy's gradient or curvature is not finite (a sigma, target or "
            "focal length far out of range?); the search stopped at its best finite pose"
        )
        return None
    return E, g, H


def energy_at(objective: Objective, y: np.ndarray) -> float:
    """E at y (NaN where it cannot be computed: a non-finite energy rejects the step)."""
    try:
        with np.errstate(all="ignore"):
            return objective.value(y)
    except NUMERICAL_ERRORS:
        return math.nan


def trial(objective: Objective, y: np.ndarray):
    """E at a trial point and, when all finite, its derivatives too (most trial steps
    are accepted, and the next iteration needs them there); where they fail, the
    energy alone decides (and :func:`derivatives_at` warns of the failure)."""
    try:
        with np.errstate(all="ignore"):
            out = objective.derivatives(y)
    except NUMERICAL_ERRORS:
        return energy_at(objective, y), None
    if _finite(*out):
        return out[0], out
    return energy_at(objective, y), None


def descend(objective, y, E, g, H, free, bounds: Bounds, damping: Damping, limit: float) -> _Step:
    """One step from ``y`` that lowers the energy, the damping raised until one does;
    a failure when the damping runs out or the time limit passes first."""
    gf = g[free]
    all_free = bool(free.all())
    Hf = H if all_free else H[np.ix_(free, free)]
    diag = damping_scale(Hf)
    singular = False
    while True:
        try:
            df = damped_step(Hf, gf, damping.lam, diag)
            singular = False
        except NUMERICAL_ERRORS:
            singular = True
            damping.after_singular()
            if damping.exhausted:
                break
            continue
        if all_free:
            step = df
        else:
            step = np.zeros(len(y))
            step[free] = df
        y_new = y + step
        if bounds is not None:
            y_new = project(y_new, bounds)
            step = y_new - y
        pred = -(g @ step) - 0.5 * step @ (H @ step)
        E_new, derivs = trial(objective, y_new)
        if math.isfinite(E_new) and E_new < E:
            damping.after_gain((E - E_new) / pred if pred > 0 else 0.0)
            return _Step(y_new, step, E_new, derivs)
        damping.after_rejection()
        if now() > limit:
            return _Step(None, reason="time limit")
        if damping.exhausted:
            break
    if singular:
        return _Step(None, reason="singular normal equations")
    return _Step(None, reason="no further decrease", converged=True)


def minimise(
    objective: Objective,
    y0: np.ndarray,
    bounds: Bounds,
    *,
    max_iterations: int,
    tol_energy: float,
    tol_step: float,
    limit: float,
    warn: Callable[[str], None],
) -> Outcome:
    """Minimise from ``y0`` (projected onto the bounds) until the relative energy
    decrease falls to ``tol_energy`` (or the step to ``tol_step``), ``max_iterations``,
    or the clock's ``limit``: an iteration starts only where one as long as the last
    still fits before it."""
    y = project(y0, bounds)
    first = derivatives_at(objective, y, warn)
    if first is None:  # the result's energy says whether the start is usable
        return Outcome(y, 0, False, "numerical failure at start")
    E, g, H = first
    damping = Damping()
    it = 0
    t_iter = 0.0  # the last iteration's duration
    while it < max_iterations:
        it += 1
        t_start = now()
        if t_start + t_iter > limit:
            return Outcome(y, it, False, "time limit")
        free = free_variables(y, g, bounds)
        if np.max(np.abs(g[free]), initial=0.0) < _GRADIENT_TOL:
            return Outcome(y, it, True, "gradient")
        step = descend(objective, y, E, g, H, free, bounds, damping, limit)
        if step.y is None:
            if step.reason == "singular normal equations":
                warn(
                    "the normal equations stayed singular under any damping; the search "
                    "stopped at its best finite pose"
                )
            return Outcome(y, it, step.converged, step.reason)
        dE = E - step.energy
        small_step = np.linalg.norm(step.dy) < tol_step * (1.0 + np.linalg.norm(y))
        y, E_old = step.y, E
        nxt = (
            step.derivatives if step.derivatives is not None else derivatives_at(objective, y, warn)
        )
        if nxt is None:  # y has the finite energy of the step: the best pose so far
            return Outcome(y, it, False, "numerical failure")
        E, g, H = nxt
        t_iter = now() - t_start
        if dE <= tol_energy * max(1.0, abs(E_old)) or small_step:
            return Outcome(y, it, True, "converged")
    return Outcome(y, it, False, "max_iterations")
