"""LPCA: a local linear model built at query time (Chai & Hodgins 2005, the paper's LPCA).

For each solve: find the ``n_neighbors`` database poses whose constrained body
points best match the query, fit PCA to those poses, and optimise inside that
subspace (no prior term). Matching uses features that ignore where the body stands
and which way it faces: the pairwise distances between the constrained points
(for 3D targets these come straight from the constraints; otherwise from the
current pose estimate). Body points are matched through the nearest joint, so the
database stores joint positions only.

Cost. Building a k-d tree over N poses is O(N log N) and happens once per set of
constrained points (cached); a query is O(log N) on average in low dimensions but
tends to O(N) as the feature dimension (number of point pairs) grows: 6 points ->
15 distances. ``posetrace eval`` reports the measured per-solve time for the
5,000-pose and the full database.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from core.errors import PriorError
from core.prior.pca import principal_axes


class LPCA:
    """Query-time local PCA. ``fit(X)`` takes full pose vectors (N, 6+D)."""

    kind = "lpca"

    def __init__(
        self, n_neighbors: int = 100, n_components: int | float = 0.95, max_components: int = 12
    ):
        self.n_neighbors = n_neighbors
        self.n_components = n_components
        self.max_components = max_components

    def fit(self, X: Any, character) -> LPCA:
        from core import kinematics as K

        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != character.n_pose:
            raise PriorError(f"LPCA: expected poses of {character.n_pose} numbers")
        if len(X) < self.n_neighbors:
            raise PriorError(f"LPCA: {len(X)} poses, fewer than n_neighbors={self.n_neighbors}")
        self.ch_ = character
        self.q_ = X[:, 6:].copy()
        self.joints_ = K.forward_batch(character, X).astype(np.float32)  # (N,J,3)
        self.n_features_in_ = character.n_coords
        self.subspace_ = None
        self._trees: dict[tuple[int, ...], tuple[cKDTree, np.ndarray]] = {}
        return self

    def _tree(self, joints: tuple[int, ...]):
        if joints not in self._trees:
            P = self.joints_[:, list(joints)]
            ia, ib = np.triu_indices(len(joints), 1)
            F = np.linalg.norm(P[:, ia] - P[:, ib], axis=-1)
            self._trees[joints] = (cKDTree(F), (ia, ib))
        return self._trees[joints]

    def neighbours(self, joints: tuple[int, ...], positions: np.ndarray) -> np.ndarray:
        """Indices of the database poses whose joints ``joints`` have pairwise distances
        closest to those of ``positions`` (len(joints), 3)."""
        if len(joints) < 2:
            return np.arange(min(self.n_neighbors, len(self.q_)))
        tree, (ia, ib) = self._tree(joints)
        f = np.linalg.norm(positions[ia] - positions[ib], axis=-1)
        _, idx = tree.query(f, k=self.n_neighbors)
        return np.atleast_1d(idx)

    def local_subspace(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Q = self.q_[idx]
        mean, lam, U = principal_axes(Q)
        total = lam.sum()
        if isinstance(self.n_components, float):
            m = int(np.searchsorted(np.cumsum(lam) / max(total, 1e-300), self.n_components) + 1)
        else:
            m = int(self.n_components)
        m = max(1, min(m, self.max_components, len(idx) - 1))
        return mean, U[:m].T

    def prepare(self, solver, cset, x_estimate: np.ndarray) -> None:
        """Set ``subspace_`` for this query from the constraints (or the estimate)."""
        from core import kinematics as K
        from core.constraints import Point3D, resolve_point

        ch = self.ch_
        pts, targets = [], []
        for c in cset.enabled():
            for spec in c.points():
                pts.append(resolve_point(ch, spec, c.label))
                targets.append(c.target if isinstance(c, Point3D) else None)
        if not pts:
            self.subspace_ = self.local_subspace(np.arange(len(self.q_))[: self.n_neighbors])
            return
        # nearest joint of each point; 3D targets where the constraint gives them
        est = K.point_positions(ch, x_estimate, K.compile_points(ch, pts))
        joints, pos = [], []
        for bp, p_est, tgt in zip(pts, est, targets, strict=True):
            end = ch.joints[bp.joint].bone
            j = bp.joint
            kids = ch.children(bp.joint)
            if kids and np.linalg.norm(bp.offset - end) < np.linalg.norm(bp.offset):
                j = kids[0]
            if j in joints:
                continue
            joints.append(j)
            pos.append(tgt if tgt is not None else p_est)
        idx = self.neighbours(tuple(joints), np.array(pos))
        self.subspace_ = self.local_subspace(idx)
