"""A search's first answer: the consensus of its minima (``SolveOptions.consensus_temperature``).

The lowest-energy minimum pulled (3D points on every joint, ``consensus_sigma_m``)
towards the mean of the hypotheses' joints, each weighted by ``exp(-(E - E_min) / T)``.
The clicks stay met; the depths the clicks leave open go to what the minima agree on,
which is closer to the truth than the one minimum the prior prefers (docs/evaluation.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from core.body import kinematics as K
from core.geometry.alignment import similarity_aligned
from core.geometry.camera import MIN_DEPTH, PinholeCamera
from core.solve.constraints import ConstraintSet, Point3D
from core.solve.figure import on_figure_of
from core.solve.options import SolveOptions, SolveResult
from core.solve.run import RunContext, now
from core.solve.scene import photo_camera

if TYPE_CHECKING:
    from core.solve.figure import Figure

#: A warm solve inside the running one: (figure, set, start pose, context) -> its minimum.
WarmSolve = Callable[["Figure", ConstraintSet, np.ndarray, RunContext], SolveResult]


def consensus_targets(
    ch, hypotheses: list[SolveResult], cam: PinholeCamera | None, options: SolveOptions
) -> np.ndarray:
    """Where the consensus pulls each joint (world metres, one row per joint of ``ch``):
    the energy-weighted mean of the hypotheses' joints (each similarity-aligned onto the
    first's: their figures may differ in size); with one photo camera ``cam`` and
    ``consensus_depth_only``, each joint on the first's ray at the mean's depth (the
    clicks decide the pixels, the minima the depths)."""
    P = [K.joint_positions(h.character(ch), h.x) for h in hypotheses]
    E = np.array([h.energy for h in hypotheses])
    w = np.exp(-(E - E.min()) / options.consensus_temperature)
    w /= w.sum()
    aligned = [P[0]] + [similarity_aligned(p, P[0]) for p in P[1:]]
    mean = sum(wi * p for wi, p in zip(w, aligned, strict=True))
    if cam is not None and options.consensus_depth_only:
        seen = P[0] @ cam.R.T + cam.t  # camera coordinates
        avg = mean @ cam.R.T + cam.t
        ok = (seen[:, 2] > MIN_DEPTH) & (avg[:, 2] > MIN_DEPTH)
        scale = avg[:, 2] / np.where(ok, seen[:, 2], 1.0)
        on_rays = np.where(ok[:, None], seen * scale[:, None], avg)
        mean = (on_rays - cam.t) @ cam.R
    return mean


def pulled_set(
    cset: ConstraintSet, first: SolveResult, names: list[str], targets: np.ndarray, sigma: float
) -> ConstraintSet:
    """A copy of ``cset`` (on ``first``'s figure) with every joint pulled to its target:
    3D points the program made (``derived``: not held to the input limits)."""
    pull = on_figure_of(cset, first)
    if pull is cset:
        pull = cset.copy()
    pull.extend(
        (
            Point3D(point=name, target=tuple(map(float, target)), sigma=sigma)
            for name, target in zip(names, targets, strict=True)
        ),
        derived=True,
    )
    return pull


def consensus(
    fig: Figure, cset: ConstraintSet, res: SolveResult, ctx: RunContext, warm_solve: WarmSolve
) -> SolveResult:
    """``res`` with its first hypothesis replaced by the hypotheses' consensus: a warm
    solve from the lowest-energy minimum pulled to :func:`consensus_targets`, scored on
    ``cset`` itself. ``res`` as it is with fewer than two hypotheses, no temperature, or
    past the deadline."""
    opt = ctx.options
    hyps = res.hypotheses or [res]
    t0 = now()
    if res.search_sigma_px and not opt.consensus_temperature:
        # no consensus (solve --lowest-energy): a misfit search's lowest minimum alone is
        # pulled onto the clicks (core.solve.click_sigma)
        hyps, opt = hyps[:1], replace(opt, consensus_temperature=1.0)
    if not opt.consensus_temperature or len(hyps) < 2 - bool(res.search_sigma_px) or ctx.late():
        return res
    first = hyps[0]
    cam = photo_camera(cset.enabled(), cset.cameras, sole=True)
    mean = consensus_targets(fig.ch, hyps, cam, opt)
    pull = pulled_set(cset, first, fig.ch.names, mean, opt.consensus_sigma_m)
    r = warm_solve(fig, pull, first.x, ctx)
    energy, terms = fig.energy(cset, r.x, opt, r.proportions)
    c = replace(
        r,
        energy=energy,
        energies=terms,
        start="consensus",
        hypotheses=[],
        minimum=replace(first, hypotheses=[]),
        warnings=[],
        anchor=(mean.copy(), opt.consensus_sigma_m),
        search_sigma_px=first.search_sigma_px,
    )
    return replace(
        c,
        hypotheses=[c, *res.hypotheses[1:]] if res.hypotheses else [],
        time_limited=res.time_limited or r.reason == "time limit",
        seconds=res.seconds + now() - t0,
    )
