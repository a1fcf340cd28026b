"""A constraint set compiled for fast repeated evaluation: its body points, its terms."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from core.body import kinematics as K
from core.body.proportions import ScaleFit
from core.body.skeleton import Character
from core.errors import ConstraintError
from core.solve.constraints import Constraint, resolve_point
from core.solve.terms import TERM_BUILDERS, Points3DTerm, Term, builder_class


class PointIndex:
    """The body points of a problem, each once: ``index(spec, where)`` resolves a body
    point (:func:`core.solve.constraints.resolve_point`, errors naming ``where``) and
    gives its row in :attr:`points`, adding it the first time."""

    def __init__(self, ch: Character):
        self.ch = ch
        self.points: list = []
        self._rows: dict[tuple, int] = {}

    def __call__(self, spec: Any, where: str) -> int:
        bp = resolve_point(self.ch, spec, where)
        key = (bp.joint, *np.round(bp.offset, 12).tolist())
        if key not in self._rows:
            self._rows[key] = len(self.points)
            self.points.append(bp)
        return self._rows[key]


@dataclass
class Problem:
    """A constraint set compiled for fast repeated evaluation (rebuild when it changes)."""

    ch: Character
    points: K.PointSet
    terms: list[Term]
    n_rows: int
    version: int = -1
    _scale_maps: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def compile(
        cls,
        ch: Character,
        cons: Sequence[Constraint],
        cameras: dict,
        extra: Sequence = (),
        derived: Collection[str] = (),
    ) -> Problem:
        """One term per constraint class and camera (:data:`core.solve.terms.
        TERM_BUILDERS`), in the order the constraints first use them. ``extra``: (body
        points, builder) pairs of energy terms that are not user constraints
        (:func:`core.solve.scene.scene_terms`); each builder gets its points' indices.
        ``derived``: ids of constraints the program made itself (not checked against
        the input limits, see :meth:`core.solve.constraints.ConstraintSet.extend`)."""
        index = PointIndex(ch)
        groups: dict[tuple, list[Constraint]] = {}
        for c in cons:
            if not c.enabled:
                continue
            if c.id not in derived:
                c.validate(ch, cameras)
            kind = builder_class(c)
            if kind is None:  # pragma: no cover
                raise ConstraintError(f"{c.label}: unsupported constraint type")
            groups.setdefault((kind, c.camera if c.screen else None), []).append(c)
        terms = [
            TERM_BUILDERS[kind](ch, group, index, cameras) for (kind, _), group in groups.items()
        ]
        for points, build in extra:
            terms.append(build([index(p, "scene prior") for p in points]))
        ps = K.compile_points(ch, index.points) if index.points else K.compile_points(ch, ["root"])
        return cls(ch, ps, terms, sum(t.rows for t in terms))

    def residuals(self, x: np.ndarray, jac: bool = True, fit: ScaleFit | None = None, z=None):
        """Stacked weighted residuals r (m,) [and Jacobian (m, 6+D)], plus each term's rows.
        With a scale ``fit`` block at ``z``: bones scaled, Jacobian (m, 6+D+G)."""
        if fit is None:
            P, J = K.point_jacobian(self.ch, x, self.points)
        else:
            P, J, Jz = K.point_scale_jacobian(
                self.ch, x, self.points, fit.bone_scale(z), self.scale_map(fit)
            )
            J = np.concatenate([J, Jz], axis=2)
        rs, Js = [], []
        for t in self.terms:
            r, Jr = t.evaluate(P, J, jac)
            rs.append(r)
            Js.append(Jr)
        if not rs:
            return np.zeros(0), (np.zeros((0, self.ch.n_pose)) if jac else None)
        r = np.concatenate(rs)
        return r, (np.concatenate(Js) if jac else None)

    def with_guides(self, targets: dict[str, np.ndarray], sigma: float) -> Problem:
        """This problem plus 3D point terms pulling joints (by name) to world targets,
        sigma ``sigma`` (the depth-flip search's guides; nothing recompiled)."""
        g = K.compile_points(self.ch, list(targets))
        m = len(self.points)
        ps = K.PointSet(
            np.concatenate([self.points.joints, g.joints]),
            np.concatenate([self.points.offsets, g.offsets]),
            np.concatenate([self.points.mask, g.mask]),
        )
        term = Points3DTerm(
            "point3d",
            [f"guide-{j}" for j in targets],
            list(range(m, m + len(targets))),
            [np.asarray(p, dtype=float) for p in targets.values()],
            [1.0 / sigma] * len(targets),
        )
        return replace(self, points=ps, terms=[*self.terms, term], n_rows=self.n_rows + term.rows)

    def scale_map(self, fit: ScaleFit):
        """:func:`core.body.kinematics.scale_map` of this problem's points (cached)."""
        key = (id(fit.A), fit.A.shape)
        if key not in self._scale_maps:
            self._scale_maps.clear()
            self._scale_maps[key] = (fit.A, K.scale_map(self.ch, self.points, fit.A))
        return self._scale_maps[key][1]

    def without_robust(self) -> Problem | None:
        """This problem with every robust 2D loss replaced by least squares (None when
        it has none): the first stage of a graduated robust solve."""
        terms = [t.without_robust() for t in self.terms]
        if all(a is b for a, b in zip(terms, self.terms, strict=True)):
            return None
        return replace(self, terms=terms)

    def nonfinite_ids(self, x: np.ndarray) -> list[str]:
        """Ids of the constraints (or scene priors) whose residuals are not finite at x."""
        P, J = K.point_jacobian(self.ch, x, self.points)
        bad: list[str] = []
        for t in self.terms:
            r, _ = t.evaluate(P, J, False)
            per = r.reshape(len(t.ids), -1) if t.ids else r.reshape(0, 1)
            bad += [i for i, row in zip(t.ids, per, strict=True) if not np.all(np.isfinite(row))]
        return bad

    def energies(self, x: np.ndarray) -> dict[str, float]:
        """Each term kind's energy at pose x (its squared residuals summed)."""
        P, J = K.point_jacobian(self.ch, x, self.points)
        out: dict[str, float] = {}
        for t in self.terms:
            r, _ = t.evaluate(P, J, False)
            out[t.kind] = out.get(t.kind, 0.0) + float(r @ r)
        return out
