"""The single-pose kernels compiled ahead of time (core.util.aot): the same numbers as
numba's, and the fallbacks (tests/test_startup.py: a one-photo solve without numba)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from core.body import _fk_kernels as jit_fk
from core.body import kinematics as K
from core.body.skeleton import default_character
from core.solve import _kernels as jit_2d
from core.solve.kernels import KERNELS
from core.util.aot import Kernels

REPO = Path(__file__).resolve().parent.parent
needs_compiler = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="no C compiler: the kernels stay numba's (just in time)",
)


def _model_args(ch):
    m = K._model(ch)
    return m, (m.parents, m.offsets, m.k_kind, m.k_cstart, m.k_frames, m.k_zeros, m.k_ax1, m.k_ax2)


@needs_compiler
def test_the_ahead_of_time_kernels_give_numbas_numbers():
    lib = K._kern.library()
    assert lib is not None, K._kern.failure
    assert K._kern.fk_single is lib.fk_single  # what kinematics calls
    ch = default_character()
    m, args = _model_args(ch)
    ps = K.compile_points(ch, list(ch.names))
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.ascontiguousarray(ch.neutral_pose() + rng.normal(0, 0.4, ch.n_pose))
        W, W0 = np.empty((m.n_joints, 3, 3)), np.empty((m.n_joints, 3, 3))
        P, P0 = np.empty((m.n_joints, 3)), np.empty((m.n_joints, 3))
        lib.fk_single(x, *args, W, P)
        jit_fk.fk_single(x, *args, W0, P0)
        assert np.allclose(P, P0, atol=1e-12) and np.allclose(W, W0, atol=1e-12)
        Q, J = np.empty((len(ps), 3)), np.empty((len(ps), 3, m.n_pose))
        Q0, J0 = np.empty_like(Q), np.empty_like(J)
        lib.points_jacobian(x, *args, ps.joints, ps.offsets, ps.mask, Q, J)
        jit_fk.points_jacobian(x, *args, ps.joints, ps.offsets, ps.mask, Q0, J0)
        assert np.allclose(Q, Q0, atol=1e-12) and np.allclose(J, J0, atol=1e-12)
        Pref, Jref = K.point_jacobian_reference(ch, x, ps)  # and numpy's reference
        assert np.allclose(Q, Pref, atol=1e-10) and np.allclose(J, Jref, atol=1e-10)


@needs_compiler
def test_the_ahead_of_time_2d_points_give_numbas_numbers():
    lib = KERNELS.library()
    assert lib is not None, KERNELS.failure
    rng = np.random.default_rng(0)
    P = rng.normal(size=(6, 3)) * 0.5
    P[:, 2] += 4.0
    P[5, 2] = -1.0  # behind the camera: the clamped depth
    J = rng.normal(size=(6, 3, 50))
    idx = np.array([0, 2, 3, 5], dtype=np.int64)
    R = np.eye(3)[:, [1, 0, 2]].T  # a transposed view: the camera's arrays in any layout
    t, f, c = np.array([0.1, -0.2, 0.3]), np.array([900.0, 910.0]), np.array([640.0, 360.0])
    tg, w = rng.normal(size=(4, 2)) * 100 + 600, np.array([0.5, 1, 2, 0.25])
    out = [(np.empty(8), np.empty((8, 50))) for _ in range(2)]
    for fn, (r, Jr) in zip((lib.points2d, jit_2d.points2d), out, strict=True):
        fn(P, J, idx, R, t, f, c, tg, w, 1e-3, True, r, Jr)
    assert np.allclose(out[0][0], out[1][0], atol=1e-9)
    assert np.allclose(out[0][1], out[1][1], atol=1e-9)


@needs_compiler
def test_the_ahead_of_time_cholesky_solves_as_lapack_does():
    from scipy.linalg.lapack import dpotrf, dpotrs

    lib = KERNELS.library()
    assert lib is not None, KERNELS.failure
    rng = np.random.default_rng(1)
    for n in (1, 2, 44, 70):
        M = rng.normal(size=(n, n))
        A, g = M @ M.T + 0.1 * np.eye(n), rng.normal(size=n)
        C, info = dpotrf(A, lower=False, clean=False)
        ref, _ = dpotrs(C, g, lower=False)
        for fn in (lib.cholesky_solve, jit_2d.cholesky_solve):
            x = np.empty(n)
            assert fn(A.copy(), g, x) == 0
            assert np.allclose(x, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    # not positive definite: the order of the failing minor, as dpotrf's info
    for bad, k in (([[1.0, 2.0], [2.0, 1.0]], 2), ([[-1.0, 0.0], [0.0, 1.0]], 1)):
        B = np.array(bad)
        assert dpotrf(B.copy())[1] == k
        for fn in (lib.cholesky_solve, jit_2d.cholesky_solve):
            assert fn(B.copy(), np.ones(2), np.empty(2)) == k
    nan = np.array([[np.nan, 0.0], [0.0, 1.0]])
    assert lib.cholesky_solve(nan, np.ones(2), np.empty(2)) == 1


def _copy_of_the_kernels(tmp_path) -> Path:
    src = tmp_path / "_fk_kernels.py"
    shutil.copy(REPO / "core" / "body" / "_fk_kernels.py", src)
    return src


def test_an_edited_kernel_is_a_new_library(tmp_path):
    src = _copy_of_the_kernels(tmp_path)
    k = Kernels(src, lambda: jit_fk, {"fk_single": "void(f8[::1])"})
    before = k.name()
    src.write_text(src.read_text() + "\n# edited\n")
    assert k.name() != before  # never the stale library
    assert Kernels(src, lambda: jit_fk, {"fk_single": "void(f8[:])"}).name() != k.name()


def test_the_kernels_fall_back_to_numba_when_the_library_cannot_be_built(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir()
    src = _copy_of_the_kernels(tmp_path)
    builds = []

    def no_compiler(self, name, path):
        builds.append(path)
        raise RuntimeError("no C compiler found")

    monkeypatch.setattr(Kernels, "_build", no_compiler)
    k = Kernels(src, lambda: jit_fk, {"fk_single": "void(f8[::1])"})
    assert k.fk_single is jit_fk.fk_single  # numba's dispatcher: the same function
    assert k.failure == "RuntimeError: no C compiler found"
    assert len(builds) == 1 and k.path().with_suffix(".failed").exists()
    again = Kernels(src, lambda: jit_fk, {"fk_single": "void(f8[::1])"})
    assert again.fk_single is jit_fk.fk_single and len(builds) == 1  # not retried
    assert again.failure == "RuntimeError: no C compiler found"
    assert again.fk_batch is jit_fk.fk_batch  # not exported: numba's always


def test_a_broken_library_file_falls_back_and_says_which(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir()
    k = Kernels(_copy_of_the_kernels(tmp_path), lambda: jit_fk, {"fk_single": "void(f8[::1])"})
    k.path().write_bytes(b"\x7fELF truncated")
    assert k.fk_single is jit_fk.fk_single
    assert str(k.path()) in k.failure


def test_posetrace_aot_0_keeps_numbas_kernels(monkeypatch):
    monkeypatch.setenv("POSETRACE_AOT", "0")
    k = Kernels(REPO / "core" / "body" / "_fk_kernels.py", lambda: jit_fk, {"fk_single": "x"})
    assert k.fk_single is jit_fk.fk_single and k.failure == "POSETRACE_AOT=0"
