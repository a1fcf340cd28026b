"""LPCA: a local linear model built at query time (Chai & Hodgins 2005, the paper's LPCA).

For each solve: find the ``n_neighbors`` database poses whose constrained body
points best match the query, fit PCA to those poses, and optimise inside that
subspace (no prior term). Matching uses features that ignore where the body stands
and which way it faces (the constrained points about their centroid, turned about
the vertical to a canonical heading; for 3D targets these come straight from the
constraints, otherwise from the current pose estimate). Body points are matched through the nearest joint, so the
database stores joint positions only. Inside the local subspace the coefficients
get the local PCA's Gaussian (as Chai & Hodgins weigh them), which keeps the
optimiser from fitting the constraints with extreme coefficients.

Cost. Building a k-d tree over N poses is O(N log N) and happens once per set of
constrained points (cached); a query is O(log N) on average in low dimensions but
tends to O(N) as the feature dimension grows (3 per constrained point: 18 for the
six-point test). ``posetrace eval`` reports the measured per-solve time for the
5,000-pose and the full database.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from core.errors import PriorError
from core.prior.pca import principal_axes


class LPCA:
    """Query-time local PCA. ``fit(X)`` takes full pose vectors (N, 6+D).

    Defaults chosen on the validation subjects (16 94 127 135; Table-1 protocol, 200
    poses, 103,645 training poses), mean error cm for (neighbours, max components,
    variance kept): (100, 12, 0.95) 5.86; (300, 12, 0.95) 5.65; (1000, 12, 0.95) 5.31;
    (300, 20, 0.99) 4.37; (1000, 20, 0.99) 4.31; (3000, 20, 0.99) 4.36. A narrow local
    model cannot even meet the constraints when the nearest poses are another
    person's, so it keeps 99% of the local variance; 300 neighbours cost less than
    1000 for the same error."""

    kind = "lpca"

    def __init__(
        self, n_neighbors: int = 300, n_components: int | float = 0.99, max_components: int = 20
    ):
        self.n_neighbors = n_neighbors
        self.n_components = n_components
        self.max_components = max_components

    def fit(self, X: Any, character) -> LPCA:
        from core.body import kinematics as K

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

    @staticmethod
    def features(P: np.ndarray) -> np.ndarray:
        """(N, M, 3) point sets -> (N, 3M) features: positions about their centroid, turned
        about the vertical so that the first two points' horizontal offset points along
        +x. Independent of where the body stands and which way it faces, but not of how
        it leans (gravity is known)."""
        P = np.asarray(P, dtype=float)
        C = P - P.mean(axis=1, keepdims=True)
        d = C[:, 1] - C[:, 0]
        ang = np.arctan2(d[:, 2], d[:, 0])
        c, s = np.cos(ang), np.sin(ang)
        x = c[:, None] * C[..., 0] + s[:, None] * C[..., 2]
        z = -s[:, None] * C[..., 0] + c[:, None] * C[..., 2]
        return np.stack([x, C[..., 1], z], axis=-1).reshape(len(P), -1)

    def _tree(self, joints: tuple[int, ...]) -> cKDTree:
        if joints not in self._trees:
            F = np.empty((len(self.q_), 3 * len(joints)), dtype=np.float32)
            for lo in range(0, len(self.q_), 65536):
                F[lo : lo + 65536] = self.features(self.joints_[lo : lo + 65536, list(joints)])
            self._trees[joints] = cKDTree(F)
        return self._trees[joints]

    def neighbours(self, joints: tuple[int, ...], positions: np.ndarray) -> np.ndarray:
        """Indices of the database poses whose joints ``joints`` best match ``positions``
        (len(joints), 3) in the :meth:`features` space."""
        if len(joints) < 2:
            return np.arange(min(self.n_neighbors, len(self.q_)))
        tree = self._tree(joints)
        _, idx = tree.query(self.features(positions[None])[0], k=self.n_neighbors)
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
        self.local_variances_ = np.maximum(lam[:m], 1e-8)
        return mean, U[:m].T

    # the local model's Gaussian over its coefficients (Chai & Hodgins 2005 weigh the
    # local PCA coefficients the same way); defined on the subspace the solver uses
    def energy(self, q: np.ndarray) -> float:
        return self.energy_grad_hess(q)[0]

    def energy_grad(self, q: np.ndarray):
        return self.energy_grad_hess(q)[:2]

    def energy_grad_hess(self, q: np.ndarray):
        if self.subspace_ is None:  # before the first query: no local model yet
            D = self.n_features_in_
            return 0.0, np.zeros(D), np.zeros((D, D))
        mean, B = self.subspace_
        lam = self.local_variances_
        z = B.T @ (np.asarray(q, dtype=float) - mean)
        E = 0.5 * float(z @ (z / lam)) + 0.5 * float(np.sum(np.log(2 * np.pi * lam)))
        g = B @ (z / lam)
        H = (B / lam) @ B.T
        return E, g, H

    @property
    def energy_lower_bound_(self) -> float:
        if self.subspace_ is None:
            return 0.0
        return 0.5 * float(np.sum(np.log(2 * np.pi * self.local_variances_)))

    def prepare(self, pts: list, targets: list, x_estimate: np.ndarray) -> None:
        """Set ``subspace_`` for this query from the constrained body points ``pts`` (each
        with its 3D target, or None where the constraint gives none: then the estimate's)."""
        from core.body import kinematics as K

        ch = self.ch_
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
