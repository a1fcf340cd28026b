"""Random natural poses from a prior, as full pose vectors standing on the floor.

What a prior generates is the plainest check of what it learnt: a prior that
samples broken poses will pull the solver towards broken poses. Samples are drawn
in the prior's feature layout (:mod:`core.prior.features`), clipped to the
character's joint-limit boxes (the solver's feasible set: the MAP pose never
leaves it either), and placed upright at the origin with the lowest foot point on
the floor (y = 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from core.body.placement import place_on_floor
from core.body.skeleton import Character
from core.geometry.rotations import matrix_to_rotvec, rotation_between
from core.prior.base import PosePrior
from core.prior.features import UP, layout_for, pose_features


@dataclass
class Samples:
    X: np.ndarray  # (n, 6+D) pose vectors
    energy: np.ndarray  # (n,) -log p of each placed pose's features under the prior
    clipped: np.ndarray  # (n,) number of coordinates clipped to the joint limits
    layout: str


def upright_rotation(u: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of the smallest rotations R with ``R^T e_y = u / |u|``:
    root orientations whose pelvis sees the world's up direction as ``u`` (heading 0)."""
    u = np.atleast_2d(np.asarray(u, dtype=float))
    return matrix_to_rotvec(rotation_between(u, np.broadcast_to(UP, u.shape)))


def sample_poses(
    prior: PosePrior, ch: Character, n: int, random_state: Any = None, clip: bool = True
) -> Samples:
    """``n`` poses from ``prior`` placed standing on the floor (see the module doc)."""
    F = prior.sample(n, random_state=random_state)
    layout = layout_for(ch, F.shape[1])
    D = ch.n_coords
    q = F[:, :D]
    outside = (q < ch.lower) | (q > ch.upper)
    if clip:
        q = ch.clip_to_limits(q)
    X = np.zeros((len(F), ch.n_pose))
    X[:, 6:] = q
    if layout == "q+up":
        X[:, 3:6] = upright_rotation(F[:, D:])
    X = place_on_floor(ch, X)
    feats = pose_features(X, layout) if len(X) else np.zeros((0, F.shape[1]))
    energy = np.array([prior.energy(f) for f in feats])
    return Samples(X, energy, outside.sum(axis=1), layout)
