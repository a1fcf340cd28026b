"""The figures a solver poses: its character, and the same scaled to other proportions
(a set's preset, a fitted figure), each with the prior on it and its compiled problem.

A solve with Fit proportions moves between figures (the preset's, then the fitted
one); each is made once and kept (the last :data:`KEPT_FIGURES`), so its kinematic
model and compiled problem stay warm.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from core.body.proportions import (
    Proportions,
    ScaleFit,
    prior_energy,
    proportions_of,
    scale_fit,
    scaled_character,
)
from core.body.skeleton import Character
from core.errors import ConstraintError
from core.solve.constraints import ConstraintSet
from core.solve.energy import PriorEnergy
from core.solve.options import SolveOptions, SolveResult
from core.solve.problem import Problem
from core.solve.scene import scene_terms

#: Scaled figures a solver keeps besides its own.
KEPT_FIGURES = 8


class Figure:
    """One character under the solver's prior: its compiled problem (rebuilt when the
    constraint set changes) and its energy."""

    def __init__(self, ch: Character, prior: Any, figures: Figures):
        self.ch = ch
        self.prior = PriorEnergy(ch, prior)
        self.figures = figures
        self._problem: Problem | None = None
        self._problem_key: tuple | None = None
        self._problem_ref: weakref.ref | None = None

    def of(self, p: Proportions | None) -> Figure:
        """The figure with proportions ``p``: this one when ``p`` is None or this
        figure's own (within rounding), else the solver's figure for them."""
        return self.figures.of(self, p)

    def problem(self, cset: ConstraintSet, options: SolveOptions) -> Problem:
        """``cset`` compiled on this figure with ``options``' scene priors (cached for
        the same live set at the same version)."""
        # (id() alone is reused once a set is freed: the weak reference says it is the same)
        key = (cset.version, options.upright, options.ground)
        same = self._problem_ref is not None and self._problem_ref() is cset
        if self._problem is None or not same or self._problem_key != key:
            cons = cset.enabled()
            extra = scene_terms(options, cset.cameras, cons)
            self._problem = Problem.compile(
                self.ch, cons, cset.cameras, extra, derived=cset.derived_ids
            )
            self._problem_ref = weakref.ref(cset)
            self._problem_key = key
        return self._problem

    def energy(
        self,
        cset: ConstraintSet,
        x: np.ndarray,
        options: SolveOptions,
        proportions: Proportions | None = None,
    ) -> tuple[float, dict[str, float]]:
        """Total energy and its terms (per constraint kind, 'prior' and, when the set
        fits proportions, 'proportions') at pose x of the figure with ``proportions``
        (default: the set's, else this figure)."""
        p = proportions if proportions is not None else cset.proportions
        fig = self.of(p)
        if fig is not self:
            return fig.energy(cset, x, options, p)
        terms = self.problem(cset, options).energies(x)
        terms["prior"] = cset.prior_weight * self.prior.energy(x)
        if p is not None and p.fit:
            terms["proportions"] = prior_energy(p)
        return float(sum(terms.values())), terms

    def proportions_for(self, cset: ConstraintSet) -> Proportions | None:
        """The set's proportions (preset, flags) with this figure's scales: the figure a
        pose found here is for."""
        p = cset.proportions
        mine = proportions_of(self.ch)
        if p is None or p.key() == mine.key():
            return p
        return Proportions(p.preset, mine.scales, p.fit, p.tie_sides)

    def fit_block(self, cset: ConstraintSet, options: SolveOptions) -> ScaleFit | None:
        """The scale variables when the set asks for Fit proportions and the options
        allow it (the bounded LM on full pose vectors only)."""
        p = self.proportions_for(cset)
        if p is None or not p.fit or not options.fit_proportions:
            return None
        if options.backend != "lm" or self.prior.subspace is not None:
            return None
        return scale_fit(self.ch, p)

    def clip(self, x: np.ndarray, options: SolveOptions) -> np.ndarray:
        """A copy of ``x`` within the joint limits (when the options respect them)."""
        x = x.copy()
        if options.respect_limits:
            x[6:] = np.clip(x[6:], self.ch.lower, self.ch.upper)
        return x

    def nonfinite(self, pb: Problem, cset: ConstraintSet, x: np.ndarray) -> ConstraintError:
        """The error when no start gives a finite energy, naming what is not finite."""
        ids = pb.nonfinite_ids(x)
        names = [cset[i].label if i in cset else i for i in ids]
        if not names and not math.isfinite(self.prior.energy(x)):
            names = ["the prior"]
        what = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
        return ConstraintError(
            f"no finite energy at any start pose (not finite: {what or 'the total energy'}); "
            "a sigma, target or focal length far out of range?"
        )


class Figures:
    """A solver's figures: its own (:attr:`own`) and up to :data:`KEPT_FIGURES` scaled
    ones, all under one prior."""

    def __init__(self, ch: Character, prior: Any):
        self.prior = prior
        self.own = Figure(ch, prior, self)
        self._scaled: dict[tuple, Figure] = {}

    def of(self, fig: Figure, p: Proportions | None) -> Figure:
        """The figure with proportions ``p`` seen from ``fig`` (see :meth:`Figure.of`)."""
        if p is None or proportions_of(fig.ch).key() == p.key():
            return fig
        ch = scaled_character(fig.ch, p)
        if ch is fig.ch:  # scales within rounding of 1: the standard figure, this one
            return fig
        if ch is self.own.ch:
            return self.own
        key = p.key()
        out = self._scaled.get(key)
        if out is None or out.ch is not ch:
            if len(self._scaled) >= KEPT_FIGURES:
                self._scaled.pop(next(iter(self._scaled)))
            out = self._scaled[key] = Figure(ch, self.prior, self)
        return out


def with_proportions(cset: ConstraintSet, p: Proportions) -> ConstraintSet:
    """A copy of ``cset`` for the figure with proportions ``p``."""
    out = cset.copy()
    out.set_proportions(p)
    return out


def on_figure_of(cset: ConstraintSet, h: SolveResult) -> ConstraintSet:
    """``cset`` for the figure minimum ``h`` was found on (its fitted proportions, the
    set's own Fit flag): a copy, or ``cset`` itself when there is nothing to change."""
    if h.proportions is None or cset.proportions is None:
        return cset
    return with_proportions(cset, h.proportions.with_fit(cset.proportions.fit))
