"""Batch work on a session's photos: each photo a job, solved (or detected) where the
work runs, its result written back by the one process that holds the session.

A :class:`PhotoJob` carries everything a worker needs (the photo's path, its constraint
set as a dict, the item's revision when it was read); the result
(:class:`PhotoResult`) carries only what the writer stores. So the same job runs in
this process, in a pool of local worker processes (:mod:`core.annotate.parallel`) or on
a Dask cluster (:mod:`core.annotate.cluster`), and the session is never touched by a
worker. Each worker process keeps its solver (prior loaded, kernels compiled) or its
detector warm between jobs: :func:`solve_photo` and :func:`detect_photo` cache them per
process and per settings.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

from core.errors import PosetraceError


@dataclass(frozen=True)
class PhotoJob:
    """One photo to work on. ``key`` names the item for the writer (the store's row id,
    stable while other processes add or remove photos); ``rev`` is its revision when
    read: a result for a photo changed since is not stored over the change."""

    key: int
    index: int  # the item's position when the job was made (for messages)
    image: str  # the photo's file, resolved
    constraints: dict
    rev: int = 0
    data: bytes | None = None  # the photo's bytes, for workers that cannot read ``image``


@dataclass(frozen=True)
class SolveSettings:
    """What ``posetrace session solve`` solves with (as ``posetrace solve``: 10 cold
    starts, 3 depth-flip hypotheses, the first answer kept)."""

    model: str | None = None
    max_seconds: float = 10.0
    starts: int = 10
    hypotheses: int = 3


@dataclass(frozen=True)
class DetectSettings:
    min_confidence: float = 0.5
    person: Any = "auto"
    depth: bool = True
    unsure: str = "weak"  # the points below min_confidence: weak constraints, or off


@dataclass(frozen=True)
class PhotoResult:
    """A job's outcome: a pose (solve) or a new constraint set (detect), or an error."""

    key: int
    index: int
    rev: int
    pose: list[float] | None = None
    proportions: dict | None = None  # the (fitted) figure the pose is for
    status: str | None = None  # posed | todo (a solve's verdict)
    constraints: dict | None = None  # detect: the photo's new constraint set
    nobody: bool = False  # detect: nobody found (the detected points were removed)
    added: int = 0  # detect: constraints added
    why: str = ""  # detect: which person and why (core.photo.find.Found.why)
    warnings: tuple[str, ...] = ()
    error: str | None = None
    seconds: float = 0.0
    worker: str = field(default_factory=lambda: f"pid {os.getpid()}")

    @property
    def ok(self) -> bool:
        return self.error is None


_SOLVERS: dict[SolveSettings, Any] = {}
_DETECTORS: dict[DetectSettings, Any] = {}


def warm_solver(settings: SolveSettings):
    """This process's ``(character, solver)`` for ``settings`` (built once: the prior
    loaded; the kernels load on the first solve)."""
    solver = _SOLVERS.get(settings)
    if solver is None:
        from core.body.skeleton import default_character
        from core.prior import load_prior
        from core.resources import DEFAULT_PRIOR, resource_path
        from core.solve.solver import SolveOptions, Solver

        path = settings.model or resource_path(DEFAULT_PRIOR)
        opts = SolveOptions(max_seconds=settings.max_seconds, candidates=settings.starts)
        ch = default_character()
        solver = (ch, Solver(ch, load_prior(path), opts))
        _SOLVERS[settings] = solver
    return solver


def solve_photo(job: PhotoJob, settings: SolveSettings) -> PhotoResult:
    """Solve one photo's constraint set as ``posetrace session solve`` does."""
    from core.annotate.clicks import solved_status
    from core.solve.constraints import ConstraintSet
    from core.solve.sketch import rederive_sketches

    t = time.perf_counter()
    try:
        ch, solver = warm_solver(settings)
        cset = ConstraintSet.from_dict(job.constraints, ch, f"items[{job.index}]")
        rederive_sketches(cset)
        res = solver.solve(cset, hypotheses=settings.hypotheses)
    except PosetraceError as exc:
        return PhotoResult(job.key, job.index, job.rev, error=str(exc), seconds=_since(t))
    return PhotoResult(
        job.key,
        job.index,
        job.rev,
        pose=[float(v) for v in res.x],
        proportions=None if res.proportions is None else res.proportions.to_dict(),
        # posed: solved with the figure pinned down (the window's rule too)
        status=solved_status(cset),
        warnings=tuple(res.warnings),
        seconds=_since(t),
    )


def warm_detector(settings: DetectSettings):
    det = _DETECTORS.get(settings)
    if det is None:
        from core.photo.detect import BlazePose

        det = BlazePose()  # core.photo.find drives its region sources itself
        _DETECTORS[settings] = det
    return det


def detect_photo(job: PhotoJob, settings: DetectSettings) -> PhotoResult:
    """Detect on one photo (its bytes when the job carries them, else its file) and
    return its new constraint set (:func:`core.photo.detect.detect_constraints`)."""
    from core.body.skeleton import default_character
    from core.photo.detect import detect_constraints

    t = time.perf_counter()
    try:
        det = warm_detector(settings)
        cons, found, n = detect_constraints(
            default_character(),
            job.constraints,
            job.data if job.data is not None else job.image,
            det,
            settings.min_confidence,
            settings.person,
            settings.depth,
            where=f"items[{job.index}]",
            name=job.image,
            unsure=settings.unsure,
        )
    except PosetraceError as exc:
        return PhotoResult(job.key, job.index, job.rev, error=str(exc), seconds=_since(t))
    return PhotoResult(
        job.key,
        job.index,
        job.rev,
        constraints=cons,
        nobody=found.person is None,
        added=n,
        why=found.why,
        seconds=_since(t),
    )


def _since(t: float) -> float:
    return time.perf_counter() - t


def run_serial(jobs, work, settings, on_result, stop=None) -> None:
    """Run ``jobs`` one by one in this process (no pool)."""
    for job in jobs:
        if stop is not None and stop.is_set():
            return
        on_result(work(job, settings))


def jobs_of(session, indices, with_bytes: bool = False) -> list[PhotoJob]:
    """The jobs of items ``indices`` of ``session`` (their constraint sets as stored)."""
    out = []
    for i in indices:
        image = str(session.resolve_image(i))
        data = None
        if with_bytes:
            with open(image, "rb") as f:
                data = f.read()
        out.append(
            PhotoJob(
                key=session.item_key(i),
                index=i,
                image=image,
                constraints=session.items[i].constraints,
                rev=session.item_revision(i),
                data=data,
            )
        )
    return out
