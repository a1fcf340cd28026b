"""The alternative poses a search offers a photo: which answer replaces the pose on
screen, and the list the user cycles through with Tab."""

from __future__ import annotations

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.metrics import mpjpe
from core.solve.solver import SolveResult

#: Energy drop (relative) a background search must bring before it replaces the pose
#: on screen: a sudden jump to a barely better pose is worse than none.
ADOPT_RELATIVE_GAIN = 1e-3

#: A search's consensus answer (core.solve.solver.SolveOptions.consensus_temperature) and the
#: lowest minimum it comes from: that minimum is offered as an alternative too when the
#: two differ by more than this (metres, mean over the joints)
SHOWN_MINIMUM_M = 0.01


def pose_distance(ch: Character, a: np.ndarray, b: np.ndarray) -> float:
    """Two poses' MPJPE (metres) on the figure ``ch``: how far apart they look."""
    return mpjpe(K.joint_positions(ch, a), K.joint_positions(ch, b))


def replaces(best: SolveResult, here: float) -> bool:
    """Whether a search's first answer replaces a pose on screen of energy ``here``: a
    minimum when it is clearly lower; a consensus (SolveOptions.consensus_temperature,
    a little above the minimum it comes from and closer to the truth than it) unless
    the pose on screen is clearly lower than its minimum."""
    gain = ADOPT_RELATIVE_GAIN * max(1.0, abs(here))
    return best.minimum_energy <= here + gain if best.minimum else best.energy < here - gain


def alternatives(
    ch: Character,
    hyps: list[SolveResult],
    x: np.ndarray,
    shown: SolveResult | None,
    energy: float,
    terms: dict,
    distinct_m: float,
) -> list[SolveResult]:
    """The poses to cycle through: the search's consensus answer first, the rest by
    energy; the lowest minimum the consensus comes from too when it looks different
    (the most natural pose by the prior); and the pose on screen ``x`` (its result
    ``shown``, else one of ``energy`` and ``terms``) unless one of them is it already
    (within ``distinct_m``)."""
    lead = [hyps[0]] if hyps[0].minimum is not None else []
    rest = list(hyps[len(lead) :])
    if lead and pose_distance(ch, lead[0].minimum.x, lead[0].x) > SHOWN_MINIMUM_M:
        rest.append(lead[0].minimum)
    # the pose on screen is one of the alternatives, whether the search found it or not
    if all(pose_distance(ch, h.x, x) > distinct_m for h in lead + rest):
        if shown is None or not np.array_equal(shown.x, x):
            shown = SolveResult(x.copy(), energy, terms, 0, 0.0, True, "on screen")
        rest.append(shown)
    return lead + sorted(rest, key=lambda h: h.energy)


def nearest(ch: Character, hyps: list[SolveResult], x: np.ndarray) -> int:
    """The index of the alternative that looks most like pose ``x``."""
    return int(np.argmin([pose_distance(ch, h.x, x) for h in hyps]))
