"""The solves the window runs off its GUI thread, and the snapshots it hands them.

A :class:`~core.annotate.posing.Posing` makes a :class:`SearchRequest` after an edit
(the thorough search, :func:`search`) and a :class:`DragRequest` per mouse move of a
drag (:func:`drag_solve`); the window's search process runs them and hands the result
back (``Posing.offer``, ``Posing.offer_drag``), which drops it when the photo changed
meanwhile. Nothing here shares state with the window: each request is plain data.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from core.annotate.anchor import ANCHOR_ID
from core.annotate.placement import HOLD_ID
from core.body.skeleton import Character
from core.errors import ConstraintError
from core.solve import sketch as sk
from core.solve.constraints import ConstraintSet
from core.solve.solver import SolveOptions, Solver, SolveResult


@dataclass
class SearchRequest:
    """A snapshot for :func:`search`, safe to hand to another thread."""

    constraints: dict
    x: np.ndarray
    version: int
    owner: int  # which Posing asked (a result never lands on another photo)
    hypotheses: int
    starts: int
    max_seconds: float
    #: False: only offer the alternatives, never replace the pose on screen (a photo
    #: just opened shows what the user left there, maybe an alternative they chose)
    adopt: bool = True
    #: False: the clicks searched at their own sigma (at least ``search_sigma_px``), not
    #: at the person's misfit (core.solve.click_sigma): the search after a drag, whose
    #: click the user put where it is
    misfit: bool = True


#: A search without the person's misfit (SearchRequest.misfit False).
OWN_SIGMA_SEARCH = {"search_sigma_share": None, "search_sigma_misfit": None}


@dataclass
class DragRequest:
    """A snapshot for one mouse move's warm solve (:func:`drag_solve`): the window
    solves a drag in a separate process, so the GUI thread only draws."""

    constraints: dict
    #: the pose on screen when asked: the warm start, and the check that nothing else
    #: moved the pose before the answer came (``Posing.offer_drag``)
    x: np.ndarray
    options: SolveOptions
    owner: int
    drag: int  # which drag of that photo (an answer never lands on a later drag)
    #: the constraints carry the program's own pulls (the consensus's anchor,
    #: :mod:`core.annotate.anchor`; the placement held on few clicks,
    #: :mod:`core.annotate.placement`): :func:`drag_solve` scores the answer's energy on
    #: the user's own set (:func:`users_own`)
    anchored: bool = False


def search(ch: Character, prior: Any, request: SearchRequest) -> SolveResult:
    """The thorough search for a snapshot (runs in the search process, or any thread:
    its own solver and constraint set, nothing shared with the window)."""
    cset = ConstraintSet.from_dict(copy.deepcopy(request.constraints), ch, "search")
    sk.rederive_sketches(cset)  # hand-written or older sketches get their constraints
    opts = SolveOptions(max_seconds=request.max_seconds, candidates=request.starts)
    if not request.misfit:
        opts = replace(opts, **OWN_SIGMA_SEARCH)
    return solve_or_say(Solver(ch, prior, opts), cset, None, max(request.hypotheses, 1), "search")


_DRAG_SOLVER: list[Solver] = []  # the drag process's solver, kept between moves


def drag_solve(ch: Character, prior: Any, request: DragRequest) -> SolveResult:
    """One mouse move's warm solve for a snapshot (in the window's drag process): the
    same solve ``Posing.drag_to`` makes, on a solver kept between calls (its figures'
    solvers and compiled kernels stay warm)."""
    if not _DRAG_SOLVER or _DRAG_SOLVER[0].ch is not ch or _DRAG_SOLVER[0].prior is not prior:
        _DRAG_SOLVER[:] = [Solver(ch, prior, request.options)]
    solver = _DRAG_SOLVER[0]
    solver.options = request.options
    cset = ConstraintSet.from_dict(request.constraints, ch, "drag")
    sk.rederive_sketches(cset)
    res = solve_or_say(solver, cset, request.x)
    if request.anchored:  # the energy shown is the user's set's, not the anchor's
        energy, terms = solver.energy(users_own(cset), res.x, res.proportions)
        res = replace(res, energy=energy, energies=terms)
    return res


#: The id prefixes of the program's own pulls a solve's copy of a set may carry.
OWN_PULLS = (ANCHOR_ID, HOLD_ID)


def users_own(cset: ConstraintSet) -> ConstraintSet:
    """``cset`` without the program's own pulls (:data:`OWN_PULLS`; in place, returned):
    the user's set, whose energy is shown."""
    for c in list(cset):
        if c.id.startswith(OWN_PULLS):
            cset.remove(c.id)
    return cset


def solve_or_say(
    solver: Solver,
    cset: ConstraintSet,
    x0: np.ndarray | None,
    hypotheses: int = 1,
    what: str = "solver",
) -> SolveResult:
    """``solver.solve(cset, x0=x0, hypotheses=hypotheses)``, a numerical failure (numpy
    or OpenCV on out-of-range input, e.g. a sigma of 1e-9 makes the normal equations
    singular) said in words as a ConstraintError: the window's solves, its drag
    process's and its search process's say it alike."""
    try:
        return solver.solve(cset, x0=x0, hypotheses=hypotheses)
    except ConstraintError:
        raise
    except Exception as exc:
        raise ConstraintError(
            f"the {what} failed on these constraints ({type(exc).__name__}: {exc}); "
            "a sigma or focal length far out of range?"
        ) from exc
