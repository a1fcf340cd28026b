"""What a solve is asked (:class:`SolveOptions`, with the scene priors' settings) and
what it answers (:class:`SolveResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.body import kinematics as K
from core.body.proportions import Proportions, scaled_character
from core.body.skeleton import Character


@dataclass(frozen=True)
class UprightPrior:
    """Settings of the upright term (:class:`core.solve.scene.UprightTerm`). Defaults
    from the training poses (the pelvis' up axis has a 0.15 sd per horizontal
    component, median tilt 8 degrees) and a camera from 10 degrees below to 30 above eye
    level (mean pitch 10 degrees down, sd 12): ``depth_mean = -sin(10 deg)``,
    ``depth_sd`` both combined."""

    side_sd: float = 0.155
    depth_sd: float = 0.25
    depth_mean: float = -0.17
    scale: float = 2.0  # Cauchy scale, in units of the sds
    weight: float = 1.0


@dataclass(frozen=True)
class GroundPrior:
    """Settings of the both-feet-on-the-floor term (:class:`core.solve.scene.FeetLevelTerm`):
    the ankles' height difference has a median of 2.7 cm in the training poses (75%:
    8.5 cm)."""

    sd: float = 0.03  # metres
    scale: float = 2.0  # Cauchy scale, in sds
    weight: float = 1.0
    pitch_mean: float = -0.17  # the camera's mean pitch as in UprightPrior.depth_mean


@dataclass
class SolveOptions:
    """How a solve searches (starts, flips, hypotheses, scene priors) and when it stops."""

    max_iterations: int = 100
    max_seconds: float = 2.0
    tol_energy: float = 1e-9  # relative energy decrease that counts as converged
    tol_step: float = 1e-9
    respect_limits: bool = True
    root_align_iterations: int = 4
    candidates: int = 3  # cold start: refine this many best-aligned starts
    align_candidates: int = 10  # cold start: root-only Gauss-Newton for this many starts
    distinct_mpjpe: float = 0.05  # metres: hypotheses closer than this are the same minimum
    backend: str = "lm"  # "lm": the hand-written bounded LM; "scipy": least_squares (trf)
    #: fit the proportions with the pose when the constraint set asks for it (its
    #: ``proportions.fit``); False keeps them fixed (dragging: warm solves stay fast)
    fit_proportions: bool = True
    upright: UprightPrior | None = None  # the pelvis' tilt against the camera's up
    ground: GroundPrior | None = None  # both feet on one floor
    #: robust 2D losses: refine each cold start under least squares first, then under
    #: the robust energy (graduated non-convexity; the robust energy alone falls into
    #: worse minima from far starts)
    robust_from_l2: bool = True
    #: depth-flip search: LM iterations of the pull towards a flipped limb (only there to
    #: reach the other basin; 100 before measured the same, docs/evaluation.md)
    flip_pull_iterations: int = 10
    #: successive halving of the cold starts: each gets this many LM iterations, then
    #: only the lowest distinct ones go on (0: refine every start). ``probe_keep`` of
    #: them in the first pass of Fit proportions (on the preset's figure, only there to
    #: find the figure), ``probe_keep_hypotheses`` in a search for several hypotheses
    #: (the alternatives need more minima than the best); a search for one pose refines
    #: all of its ``candidates``
    probe_iterations: int = 5
    probe_keep: int = 1
    probe_keep_hypotheses: int = 6
    #: depth flips: LM iterations of the release before the flips are pruned (0: refine
    #: every flip fully); then only the ``flip_keep`` lowest go on
    flip_probe_iterations: int = 3
    flip_keep: int = 5
    #: Fit proportions, cold: search again on the fitted figure (its starts align better)
    refit_search: bool = True
    #: with ``refit_search``: the first search (on the preset's figure) also tries the
    #: depth flips (False: its starts only; the flips are searched on the fitted figure)
    first_pass_flips: bool = False
    #: the multi-start and depth-flip search's convergence test (relative energy
    #: decrease); the poses it keeps are then refined to ``tol_energy``
    search_tol_energy: float = 1e-4
    #: a cold solve looks for its minima with the 2D points' sigmas raised to at least
    #: this many pixels, then refines each minimum at the points' own sigmas (None:
    #: search at the own sigmas). Tight clicks (the window's 2 px) make the search bend
    #: the body to meet each click's few pixels of error and rank the minima by that; at
    #: 4 px it ranks them by the pose. Chosen on the validation subjects' honest photo
    #: case, docs/evaluation.md
    search_sigma_px: float | None = 4.0
    #: clicks without a sigma of their own: searched at the person's misfit, ranked there,
    #: the answer pulled onto them (:mod:`core.solve.click_sigma`; None: not, "refine")
    search_sigma_share: float | None = 0.01  # first: this share of the person's size
    search_sigma_misfit: float | None = 2.4  # then: this x the lowest minimum's residuals
    search_sigma_share_max: float = 0.03  # at most this share of the person's size
    search_answer: str = "pull"
    #: a search for several hypotheses answers first with their consensus: the
    #: lowest-energy minimum pulled (3D points on every joint, ``consensus_sigma_m``)
    #: towards the mean of the hypotheses' joints, each weighted by exp(-(E - E_min) /
    #: T). The clicks stay met; the depths the clicks leave open go to what the minima
    #: agree on, which is closer to the truth than the one minimum the prior prefers
    #: (honest photos: 0.45 and 0.38 cm on two validation samples, 0.78 on the test
    #: subjects; docs/evaluation.md). None or 0: the lowest-energy minimum first
    consensus_temperature: float | None = 10.0
    consensus_sigma_m: float = 0.03  # metres: the pull on each joint
    #: with one camera holding the 2D constraints, pull each joint only along that
    #: camera's ray through the minimum's pixel (the clicks keep the pixels: 2.6 px
    #: from 4 px clicks against 2.9 for the full 3D pull, at the same gain)
    consensus_depth_only: bool = True


@dataclass
class SolveResult:
    """A solved pose with its energy (and, from a search, its alternatives)."""

    x: np.ndarray
    energy: float
    energies: dict[str, float]
    iterations: int
    seconds: float
    converged: bool
    reason: str
    start: str = ""
    hypotheses: list[SolveResult] = field(default_factory=list)
    #: the time cap cut the search short (fewer starts or flips tried than planned)
    time_limited: bool = False
    #: the figure's proportions this pose is for (fitted when the set asked for a fit);
    #: None: the solver's character as it is
    proportions: Proportions | None = None
    #: numerical failures met on the way (a PnP that could not run, singular normal
    #: equations): the pose is the best finite one found despite them
    warnings: list[str] = field(default_factory=list)
    #: a consensus pose (:attr:`SolveOptions.consensus_temperature`): the lowest-energy
    #: minimum it was pulled from
    minimum: SolveResult | None = None
    #: a consensus pose: the targets its joints were pulled to (world metres, one row
    #: per joint of the solver's character) and the pull's sigma in metres. The
    #: consensus is the minimum of the set's energy plus that pull, so a warm solve that
    #: keeps the pull starts where it is (the window's drags and turns: ``Posing``), while one
    #: without it settles at the nearest minimum of the set's energy
    anchor: tuple[np.ndarray, float] | None = None
    #: per camera, the sigma (px) of the clicks without one of their own in the energy
    #: the search ranked by (:mod:`core.solve.click_sigma`); None: their own
    search_sigma_px: dict[str, float] | None = None

    @property
    def lowest(self) -> SolveResult:
        """The lowest-energy minimum behind this pose: :attr:`minimum`, or itself."""
        return self if self.minimum is None else self.minimum

    @property
    def minimum_energy(self) -> float:
        """The energy of the lowest minimum behind this pose (its own for a minimum)."""
        return self.lowest.energy

    def character(self, ch: Character) -> Character:
        """The character the pose is for (``ch`` scaled by :attr:`proportions`)."""
        return ch if self.proportions is None else scaled_character(ch, self.proportions)

    def to_dict(self, ch: Character | None = None) -> dict:
        d = {
            "pose": [float(v) for v in self.x],
            "energy": self.energy,
            "energies": self.energies,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "converged": self.converged,
            "reason": self.reason,
            "start": self.start,
            "time_limited": self.time_limited,
        }
        if self.minimum is not None:
            d["minimum_energy"] = self.minimum.energy
        if self.search_sigma_px is not None:
            d["search_sigma_px"] = dict(self.search_sigma_px)
        if self.proportions is not None:
            d["proportions"] = self.proportions.to_dict()
        if self.warnings:
            d["warnings"] = list(self.warnings)
        if ch is not None:
            P = K.joint_positions(self.character(ch), self.x)
            d["pose_layout"] = ["tx", "ty", "tz", "rx", "ry", "rz"] + ch.coord_names
            d["joints"] = {n: [float(v) for v in p] for n, p in zip(ch.names, P, strict=True)}
        if self.hypotheses:
            d["hypotheses"] = [h.to_dict(ch) for h in self.hypotheses]
        return d
