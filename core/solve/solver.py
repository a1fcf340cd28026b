"""MAP pose: minimise the constraint terms plus w_prior * E_prior, inside the joint limits.

    E(x) = sum_c |r_c(x)|^2 + w * E_prior(q),   x = (t, r, q),  lower <= q <= upper

:class:`Solver` is the facade; the pieces, one idea each:

* :mod:`core.solve.options` what a solve is asked and answers (:class:`SolveOptions`,
  :class:`SolveResult`);
* :mod:`core.solve.terms` the constraint terms (residuals with analytic Jacobians) and
  one builder per constraint type; :mod:`core.solve.scene` the photo's camera and the
  upright and ground priors; :mod:`core.solve.problem` a set compiled into terms;
* :mod:`core.solve.energy` the energy in the solver's variables, the prior exactly
  (gradient and a Gauss-Newton-style positive definite Hessian);
  :mod:`core.solve.lm` the bounded Levenberg-Marquardt that minimises it (every step
  accepted or rejected on the real energy; bounds by an active set, steps projected),
  :mod:`core.solve.refine` one start refined by it (or by scipy);
* :mod:`core.solve.starts` the cold starts and depth flips, :mod:`core.solve.search`
  the search over them (successive halving, hypotheses, Fit proportions),
  :mod:`core.solve.consensus` its first answer; :mod:`core.solve.figure` the figures
  of other proportions a solve moves between;
* :mod:`core.solve.run` a running solve's context (one deadline, its warnings), passed
  explicitly through the search.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.proportions import Proportions
from core.body.skeleton import Character
from core.solve import kernels, search
from core.solve.constraints import ConstraintSet
from core.solve.energy import ZERO_ENERGY
from core.solve.figure import Figure, Figures
from core.solve.options import GroundPrior, SolveOptions, SolveResult, UprightPrior
from core.solve.problem import Problem
from core.solve.run import NUMERICAL_ERRORS
from core.solve.scene import scene_terms
from core.solve.starts import align_root, depth_flip_targets, start_poses
from core.solve.terms import FRAME_ARM, robust_kernel

__all__ = [
    "FRAME_ARM",
    "NUMERICAL_ERRORS",
    "ZERO_ENERGY",
    "GroundPrior",
    "Problem",
    "SolveOptions",
    "SolveResult",
    "Solver",
    "UprightPrior",
    "depth_flip_targets",
    "robust_kernel",
    "scene_terms",
]


class Solver:
    """MAP solver for one character and one prior (None: plain IK, no prior term).

    ``options.max_seconds`` caps a whole :meth:`solve` (every start, the depth-flip
    search, the proportions fit): each loop checks one deadline, so a solve returns
    within the cap plus one LM iteration. ``options`` may be changed between solves."""

    def __init__(self, ch: Character, prior: Any = None, options: SolveOptions | None = None):
        self.ch = ch
        self.prior = prior
        self.options = options or SolveOptions()
        self._figures = Figures(ch, prior)
        _compile_kernels(ch)  # JIT compilation must not count against a solve's time cap

    def solve(
        self,
        cset: ConstraintSet,
        x0: np.ndarray | None = None,
        hypotheses: int = 1,
        starts: Sequence[np.ndarray] | None = None,
    ) -> SolveResult:
        """Best pose for the constraint set. ``x0``: warm start (dragging); ``starts``:
        explicit cold-start poses (default: the prior's component means)."""
        return search.solve(self.figure(), cset, x0, hypotheses, starts, self.options)

    def energy(
        self, cset: ConstraintSet, x: np.ndarray, proportions: Proportions | None = None
    ) -> tuple[float, dict[str, float]]:
        """Total energy and its terms (per constraint kind, 'prior' and, when the set
        fits proportions, 'proportions') at pose x of the figure with ``proportions``
        (default: the set's, else this solver's character)."""
        return self.figure().energy(cset, x, self.options, proportions)

    def figure(self, p: Proportions | None = None) -> Figure:
        """The figure with proportions ``p`` (None: this solver's character): the one a
        pose for them is solved on (made once and kept)."""
        return self._figures.own.of(p)

    def problem(self, cset: ConstraintSet) -> Problem:
        """``cset`` compiled on this solver's character (cached while it is unchanged)."""
        return self.figure().problem(cset, self.options)

    @property
    def prior_layout(self) -> str:
        return self.figure().prior.layout

    @property
    def has_density(self) -> bool:
        """False for no prior and for the subspace-only PCA baseline."""
        return self.figure().prior.has_density

    def prior_energy(self, x: np.ndarray) -> float:
        """E_prior at full pose x (0 without a density)."""
        return self.figure().prior.energy(x)

    def start_poses(self) -> list[tuple[str, np.ndarray]]:
        """Joint coordinates of the cold-start candidates (component means, or the rest)."""
        return start_poses(self.ch, self.prior)

    def align_root(
        self, pb: Problem, cset: ConstraintSet, x: np.ndarray, closed_form: bool = True
    ) -> np.ndarray:
        """Root translation/orientation that best fits the constraints for fixed q:
        closed form first (PnP on 2D points, Kabsch on 3D points), then a few root-only
        Gauss-Newton steps on all constraints."""
        return align_root(
            self.ch, pb, cset, x, self.options.root_align_iterations, closed_form=closed_form
        )


_COMPILED = False


def _compile_kernels(ch: Character) -> None:
    """Run FK and the point Jacobian once per process, so numba's compilation (or the
    loading of its cache) happens before any solve starts its clock."""
    global _COMPILED
    if _COMPILED:
        return
    import cv2  # noqa: F401  (the root aligner's PnP: its first import takes ~0.1 s)

    x = ch.neutral_pose()
    K.joint_positions(ch, x)
    K.point_jacobian(ch, x, K.compile_points(ch, [ch.names[0]]))
    kernels.warm_up()
    _COMPILED = True
