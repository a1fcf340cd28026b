"""A running solve's context: its one deadline, its warnings and its refines' stopping rule.

Made once per :meth:`core.solve.solver.Solver.solve` and passed explicitly to every step
of the search (nothing of a running solve is kept on the solver): a step that needs a
narrower deadline or a looser stopping rule passes on a changed copy
(:meth:`RunContext.until`, :meth:`RunContext.searching`, :meth:`RunContext.capped`);
the copies share the one list of warnings, so every numerical failure met anywhere in
the solve ends in :attr:`core.solve.options.SolveResult.warnings`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from core.solve.options import SolveOptions

#: What linear algebra raises on singular or overflowing systems: caught where it
#: happens, so a solve ends in the best finite pose found so far (with a warning in
#: :attr:`core.solve.options.SolveResult.warnings`) or a ConstraintError naming the
#: constraints.
NUMERICAL_ERRORS = (np.linalg.LinAlgError, FloatingPointError, OverflowError, ZeroDivisionError)

#: Share of ``max_seconds`` a solve's search may use: what follows it (the result's
#: energies, the choice of distinct hypotheses) takes at most the rest.
SEARCH_SHARE = 0.98


def now() -> float:
    """The solver's clock (every time cap and duration of a solve reads this one)."""
    return time.perf_counter()


@dataclass(frozen=True)
class RunContext:
    """One solve: its options, deadline and warnings, and the stopping rule of the
    Levenberg-Marquardt refines it runs (the options', or the search's looser one)."""

    options: SolveOptions
    #: :func:`now` at which the solve must stop
    deadline: float
    #: the refines' LM iteration cap
    max_iterations: int
    #: the refines' convergence test (relative energy decrease)
    tol_energy: float
    #: numerical failures met on the way, each once, in order
    warnings: list[str] = field(default_factory=list)

    @classmethod
    def start(cls, options: SolveOptions) -> RunContext:
        """A solve starting now, capped at ``options.max_seconds``."""
        return cls(
            options=options,
            deadline=now() + SEARCH_SHARE * options.max_seconds,
            max_iterations=options.max_iterations,
            tol_energy=options.tol_energy,
        )

    def late(self) -> bool:
        """Past the deadline."""
        return now() > self.deadline

    def warn(self, message: str) -> None:
        """Note a numerical failure (once)."""
        if message not in self.warnings:
            self.warnings.append(message)

    def until(self, deadline: float) -> RunContext:
        """This solve with an earlier deadline (a part of it that leaves time for the rest)."""
        return replace(self, deadline=deadline)

    def searching(self, has_density: bool) -> RunContext:
        """The stopping rule of the refines that only compare starts and flips: the
        options' ``search_tol_energy`` (the poses kept are polished to ``tol_energy``).
        Without a density the minima are flat valleys, where a loose stop moves them:
        the options' own rule then."""
        opt = self.options
        tol = max(opt.tol_energy, opt.search_tol_energy)
        if tol == opt.tol_energy or not has_density:
            return self
        return replace(self, tol_energy=tol)

    def capped(self, iterations: int, has_density: bool) -> RunContext:
        """:meth:`searching` with its own LM iteration cap (a probe, a flip's pull)."""
        cap = min(iterations, self.options.max_iterations)
        return replace(self.searching(has_density), max_iterations=cap)
