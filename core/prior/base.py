"""The one estimator API every pose prior follows, plus input checks and model files.

A prior is a density ``p(q)`` over joint coordinates ``q in R^D`` (root excluded).
Training and evaluation follow scikit-learn (``fit``, ``score_samples``, ``score``,
``sample``; fitted attributes end in ``_``; ``__init__`` only stores arguments).
The MAP solver uses the single-pose hot path ``energy`` / ``energy_grad`` /
``energy_grad_hess`` with ``E(q) = -log p(q)`` and ``energy_lower_bound_`` (a
constant ``c <= E(q)`` for every ``q``), so the prior can enter a least-squares
solver as the residual ``sqrt(2 (E - c))``.

Models are ``.npz`` files written with ``allow_pickle=False``: every file holds a
``format_version`` and a ``kind`` array, and loading checks every array (presence,
shape, dtype, finiteness, positivity) so that a truncated or hand-edited file raises
:class:`~core.errors.ModelFormatError` instead of loading as a silently broken prior.
"""

from __future__ import annotations

import inspect
import json
import math
import os
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from core.errors import ModelFormatError, PriorError

LOG_2PI = float(np.log(2.0 * np.pi))

_KINDS: dict[str, type[PosePrior]] = {}


def register_kind(cls: type[PosePrior]) -> type[PosePrior]:
    """Class decorator: make ``load_prior`` dispatch files of ``cls.kind`` to ``cls``."""
    _KINDS[cls.kind] = cls
    return cls


def check_poses(Q: Any, n_features: int | None = None, *, what: str = "poses") -> np.ndarray:
    """Return ``Q`` as a 2-D float array (float32 kept, anything else -> float64).

    Raises :class:`PriorError` naming the problem: not 2-D, empty, not numbers, wrong
    number of coordinates (``expected 42 coordinates, got 40``), or the first row with
    a NaN / inf (``row 17 contains NaN``; rows count from 0).
    """
    try:
        arr = np.asarray(Q)
    except Exception as exc:  # ragged lists and the like
        raise PriorError(f"{what}: cannot be read as an array of numbers ({exc})") from None
    if arr.dtype.kind not in "fiub":
        raise PriorError(f"{what}: expected numbers, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise PriorError(
            f"{what}: expected a 2-D array (N poses, D coordinates), got shape {arr.shape}"
        )
    if arr.shape[0] == 0:
        raise PriorError(f"{what}: no poses (0 rows)")
    if n_features is not None and arr.shape[1] != n_features:
        raise PriorError(f"{what}: expected {n_features} coordinates, got {arr.shape[1]}")
    if arr.shape[1] == 0:
        raise PriorError(f"{what}: poses have 0 coordinates")
    if arr.dtype != np.float32:
        arr = np.asarray(arr, dtype=np.float64)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        bad = "NaN" if np.isnan(arr[row]).any() else "inf"
        raise PriorError(f"{what}: row {row} contains {bad}")
    return arr


def check_pose(q: Any, n_features: int) -> np.ndarray:
    """One pose for the hot path: a float64 vector of length ``n_features``."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (n_features,):
        got = q.shape[0] if q.ndim == 1 else q.shape
        raise PriorError(f"pose: expected {n_features} coordinates, got {got}")
    return q


def _nonfinite_pose(q: np.ndarray) -> PriorError:
    bad = np.flatnonzero(~np.isfinite(q))
    kind = "NaN" if bad.size and np.isnan(q[bad[0]]) else "inf"
    if bad.size:
        return PriorError(f"pose: coordinate {int(bad[0])} is {kind}")
    return PriorError("pose: energy is not finite (pose too far from the prior's support)")


class PosePrior(ABC):
    """Base of every pose prior (see the module docstring for the contract).

    Subclasses set ``kind``, implement ``fit``, ``score_samples``, ``sample`` and
    ``_energy`` (the hot path), and ``_to_arrays`` / ``_set_from_arrays`` for files.
    """

    kind: ClassVar[str] = ""
    format_version: ClassVar[int] = 1
    #: (mean (D,), orthonormal basis (D, m)) for priors that restrict the solver to a
    #: linear subspace; ``None`` for full-space priors.
    subspace_: tuple[np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------- evaluation
    @abstractmethod
    def fit(self, Q: Any) -> PosePrior: ...

    @abstractmethod
    def score_samples(self, Q: Any) -> np.ndarray:
        """Log density of each pose, shape (N,)."""

    @abstractmethod
    def sample(self, n: int, random_state: Any = None) -> np.ndarray:
        """``n`` poses drawn from the prior, shape (n, D)."""

    def score(self, Q: Any) -> float:
        """Mean log density per pose (higher is better)."""
        return float(np.mean(self.score_samples(Q)))

    # --------------------------------------------------------------- hot path
    @abstractmethod
    def _energy(self, q: np.ndarray, order: int) -> tuple:
        """``order`` 0: (E,), 1: (E, g), 2: (E, g, H) for a checked float64 pose."""

    def energy(self, q: Any) -> float:
        """``-log p(q)`` for one pose ``q`` of shape (D,)."""
        q = check_pose(q, self._fitted_dim())
        E = self._energy(q, 0)[0]
        if not math.isfinite(E):
            raise _nonfinite_pose(q)
        return E

    def energy_grad(self, q: Any) -> tuple[float, np.ndarray]:
        """``(E, dE/dq)`` for one pose."""
        q = check_pose(q, self._fitted_dim())
        E, g = self._energy(q, 1)
        if not math.isfinite(E):
            raise _nonfinite_pose(q)
        return E, g

    def energy_grad_hess(self, q: Any) -> tuple[float, np.ndarray, np.ndarray]:
        """``(E, g, H)`` with ``H`` a symmetric positive (semi)definite D x D matrix.

        ``H`` is exact for a single Gaussian; mixtures document their approximation.
        """
        q = check_pose(q, self._fitted_dim())
        E, g, H = self._energy(q, 2)
        if not math.isfinite(E):
            raise _nonfinite_pose(q)
        return E, g, H

    def _fitted_dim(self) -> int:
        try:
            return self.n_features_in_
        except AttributeError:
            raise PriorError(
                f"this {type(self).__name__} is not fitted yet: call fit() or load()"
            ) from None

    n_features_in_: int

    # ------------------------------------------------------------------ files
    @abstractmethod
    def _to_arrays(self) -> dict[str, np.ndarray]:
        """The model's arrays (float64 / int64) for ``save``."""

    @abstractmethod
    def _set_from_arrays(self, reader: ModelReader) -> None:
        """Set the fitted attributes from a file (check every array with ``reader``)."""

    #: Names of fitted diagnostics (``n_iter_``, ...) kept in the file's ``info`` JSON.
    _info_keys: ClassVar[tuple[str, ...]] = ()

    def get_params(self) -> dict[str, Any]:
        """Constructor arguments, as in scikit-learn."""
        names = inspect.signature(type(self).__init__).parameters
        return {n: getattr(self, n) for n in names if n != "self" and hasattr(self, n)}

    def save(self, path: str | os.PathLike) -> None:
        """Write the fitted prior to ``path`` exactly as given (an .npz, written atomically).

        Constructor arguments that are plain JSON values go in the ``params`` array (so
        a file says how it was trained); callbacks and generators are not kept.
        """
        self._fitted_dim()
        params = {k: v for k, v in self.get_params().items() if _is_plain_json(v)}
        info = {k: _jsonable(getattr(self, k)) for k in self._info_keys if hasattr(self, k)}
        arrays = {
            "format_version": np.array(self.format_version, dtype=np.int64),
            "kind": np.array(self.kind),
            "params": np.array(json.dumps(params, sort_keys=True)),
            "info": np.array(json.dumps(info, sort_keys=True)),
        }
        for name, value in self._to_arrays().items():
            arrays[name] = np.asarray(value, order="C")
        atomic_write_npz(Path(path), arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> PosePrior:
        """Read a prior written by ``save``; raises :class:`ModelFormatError` if unusable."""
        reader = ModelReader(path)
        reader.expect_kind(cls.kind, cls.format_version)
        names = inspect.signature(cls.__init__).parameters
        params = {k: v for k, v in reader.json("params").items() if k in names and k != "self"}
        try:
            prior = cls(**params)
        except TypeError as exc:
            raise ModelFormatError(
                f"{reader.path}: array 'params' does not fit {cls.__name__}: {exc}"
            ) from None
        prior._set_from_arrays(reader)
        info = reader.json("info")
        for key in cls._info_keys:
            if key in info:
                value = info[key]
                if isinstance(value, list):
                    try:
                        value = np.array(value, dtype=float)
                    except (TypeError, ValueError):
                        raise reader.fail("info", f"has a non-numeric list for '{key}'") from None
                setattr(prior, key, value)
        return prior


def _is_plain_json(value: Any) -> bool:
    if value is None or isinstance(value, bool | int | float | str):
        return True
    if isinstance(value, list | tuple):
        return all(_is_plain_json(v) for v in value)
    return False


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def load_prior(path: str | os.PathLike) -> PosePrior:
    """Load any prior written by ``save``, choosing the class from its ``kind`` array."""
    reader = ModelReader(path)
    kind = reader.kind()
    cls = _KINDS.get(kind)
    if cls is None:
        known = ", ".join(sorted(_KINDS)) or "none"
        raise ModelFormatError(f"{reader.path}: unknown prior kind '{kind}' (known: {known})")
    return cls.load(path)


def atomic_write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` through :func:`core.util.fileio.atomic_open` (temporary sibling, fsync,
    rename, the usual permissions)."""
    from core.util.fileio import atomic_open

    with atomic_open(path, "wb") as f:
        np.savez(f, **arrays)


class ModelReader:
    """The arrays of a model .npz, each header checked and each array read only when
    asked for (:class:`core.util.npzio.NpzReader`), then checked on request.

    Every error is a :class:`ModelFormatError` naming the file and the array.
    """

    def __init__(self, path: str | os.PathLike):
        from core.util.fileio import check_regular_file
        from core.util.npzio import NpzReader

        self.path = str(path)
        p = Path(self.path)
        if not p.exists():
            raise ModelFormatError(f"{self.path}: file not found")
        if p.is_dir():
            raise ModelFormatError(f"{self.path}: is a folder, not a model file")
        check_regular_file(p, ModelFormatError, 2**62)  # a pipe would block
        try:
            with open(self.path, "rb") as fh:
                head = fh.read(4)
        except OSError as exc:
            raise ModelFormatError(f"{self.path}: cannot read ({exc.strerror or exc})") from None
        magic = b"PK\x03\x04"  # every .npz is a zip archive
        if magic.startswith(head) and len(head) < 4:
            raise ModelFormatError(
                f"{self.path}: not a readable model file (truncated or corrupt?): {len(head)} bytes"
            )
        if head != magic:
            raise ModelFormatError(
                f"{self.path}: not an .npz model file (a prior is the .npz that "
                "'posetrace train' writes)"
            )
        self.arrays = NpzReader(self.path, ModelFormatError, "a model file")

    def raw(self, name: str) -> np.ndarray:
        if name not in self.arrays:
            raise ModelFormatError(f"{self.path}: missing array '{name}'")
        return self.arrays[name]

    def kind(self) -> str:
        if "kind" not in self.arrays and {"poses", "root", "clip"} <= set(self.arrays):
            raise ModelFormatError(
                f"{self.path}: this is a pose database, not a prior (train one with "
                "'posetrace train' or omit --model for the shipped prior)"
            )
        arr = self.raw("kind")
        if arr.dtype.kind != "U" or arr.shape != ():
            raise ModelFormatError(f"{self.path}: array 'kind' must be a single string")
        return str(arr)

    def expect_kind(self, kind: str, version: int) -> None:
        got = self.kind()
        if got != kind:
            raise ModelFormatError(f"{self.path}: array 'kind' is '{got}', expected '{kind}'")
        v = self.raw("format_version")
        if v.shape != () or v.dtype.kind not in "iu":
            raise ModelFormatError(f"{self.path}: array 'format_version' must be one integer")
        if int(v) != version:
            raise ModelFormatError(
                f"{self.path}: array 'format_version' is {int(v)}; this version of posetrace "
                f"reads {kind} format {version}"
            )

    def json(self, name: str) -> dict[str, Any]:
        arr = self.raw(name)
        if arr.dtype.kind != "U" or arr.shape != ():
            raise ModelFormatError(f"{self.path}: array '{name}' must be a single JSON string")
        from core.util.fileio import loads_json

        value = loads_json(str(arr), ModelFormatError, f"{self.path}: array '{name}'")
        if not isinstance(value, dict):
            raise ModelFormatError(f"{self.path}: array '{name}' must hold a JSON object")
        return value

    def get(
        self,
        name: str,
        shape: tuple[int | None, ...],
        *,
        positive: bool = False,
        dtype: str = "float64",
    ) -> np.ndarray:
        """The array ``name`` checked for dtype, shape (``None`` = any size), finiteness
        and (``positive``) strict positivity."""
        arr = self.raw(name)
        if arr.dtype != np.dtype(dtype):
            raise ModelFormatError(
                f"{self.path}: array '{name}' has dtype {arr.dtype}, expected {dtype}"
            )
        ok = arr.ndim == len(shape) and all(
            want is None or want == got for want, got in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise ModelFormatError(
                f"{self.path}: array '{name}' has shape {arr.shape}, expected {want}"
            )
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            raise ModelFormatError(f"{self.path}: array '{name}' contains NaN or inf")
        if positive and not (arr > 0).all():
            raise ModelFormatError(f"{self.path}: array '{name}' must be > 0 everywhere")
        return np.array(arr)  # own, writeable copy

    def fail(self, name: str, problem: str) -> ModelFormatError:
        return ModelFormatError(f"{self.path}: array '{name}' {problem}")

    def weights(self, name: str, k: int | None) -> np.ndarray:
        """Mixture weights: shape (k,), > 0, summing to 1 within 1e-6."""
        w = self.get(name, (k,), positive=True)
        if w.size == 0:
            raise self.fail(name, "is empty")
        if abs(w.sum() - 1.0) > 1e-6:
            raise self.fail(name, f"sums to {w.sum():.9g}, expected 1")
        return w / w.sum()


def random_state(seed: Any) -> np.random.Generator:
    """``None`` / int / Generator / RandomState -> a numpy Generator."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, np.random.RandomState):
        return np.random.default_rng(seed.randint(0, 2**31 - 1))
    return np.random.default_rng(seed)


def check_n_samples(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise PriorError(f"sample: n must be a non-negative integer, got {n!r}")
    return int(n)


def mixture_lower_bound(log_weights: np.ndarray, log_dets: np.ndarray, dim: int) -> float:
    """A constant ``c <= -log p(q)`` for every ``q`` of a Gaussian mixture.

    Each component density is at most its peak ``(2 pi)^(-D/2) det(Sigma_k)^(-1/2)``,
    so ``p(q) <= sum_k pi_k peak_k`` and ``-log p(q) >= -logsumexp_k(log pi_k +
    log peak_k)``. (The tempting ``min_k (-log pi_k - log peak_k)`` is *not* a bound:
    two identical components at the same mean break it by ``log 2``.) Equality
    holds for one component at its mean.
    """
    a = np.asarray(log_weights) - 0.5 * (dim * LOG_2PI + np.asarray(log_dets))
    m = a.max()
    return float(-(m + np.log(np.exp(a - m).sum())))
