"""MFA pose prior: EM correctness, density, hot path, model files, bad input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

import core.prior.mfa as mfa_module
from core.errors import ModelFormatError, PriorError
from core.prior import MFA, load_prior

# ----------------------------------------------------------------- test data


def known_mfa(rng, K=3, D=8, d=2, shared=True):
    """Parameters of a well-separated MFA."""
    weights = np.array([0.5, 0.3, 0.2])[:K]
    weights = weights / weights.sum()
    means = rng.normal(size=(K, D)) * 3.0
    loadings = rng.normal(size=(K, D, d))
    psi = rng.uniform(0.05, 0.25, size=D if shared else (K, D))
    return weights, means, loadings, psi


def draw(params, n, rng):
    weights, means, loadings, psi = params
    K, D, d = loadings.shape
    ks = rng.choice(K, size=n, p=weights)
    s = rng.normal(size=(n, d))
    sd = np.sqrt(psi if psi.ndim == 1 else psi[ks])
    return means[ks] + np.einsum("nda,na->nd", loadings[ks], s) + rng.normal(size=(n, D)) * sd


def dense_logpdf(params, Q):
    weights, means, loadings, psi = params
    cols = []
    for k in range(len(weights)):
        p = psi if psi.ndim == 1 else psi[k]
        cov = loadings[k] @ loadings[k].T + np.diag(p)
        cols.append(np.log(weights[k]) + multivariate_normal(means[k], cov).logpdf(Q))
    return logsumexp(np.stack(cols, axis=1), axis=1)


def realistic_poses(n=3000, D=42, seed=0):
    """Pose-like data: a few 'activities', each a smooth periodic curve in joint space
    plus a per-subject style offset and noise; hinge coordinates clipped at 0 (knees
    cannot bend backwards) and two constant coordinates (like CMU's clavicles)."""
    rng = np.random.default_rng(seed)
    n_act = 4
    phase = rng.uniform(0, 2 * np.pi, size=n)
    act = rng.integers(0, n_act, size=n)
    harmonics = np.stack([np.cos(phase), np.sin(phase), np.cos(2 * phase), np.sin(2 * phase)], 1)
    coef = rng.normal(scale=0.4, size=(n_act, 4, D))
    base = rng.normal(scale=0.3, size=(n_act, D))
    style = rng.normal(size=(n, 2)) @ rng.normal(scale=0.1, size=(2, D))
    Q = base[act] + np.einsum("nh,nhd->nd", harmonics, coef[act]) + style
    Q += rng.normal(scale=0.03, size=Q.shape)
    hinges = [13, 16, 20, 24]
    Q[:, hinges] = np.maximum(Q[:, hinges], 0.0)
    Q[:, [6, 7]] = 0.0
    return Q


@pytest.fixture(scope="module")
def known():
    rng = np.random.default_rng(7)
    params = known_mfa(rng)
    return params, draw(params, 3000, rng), draw(params, 3000, rng)


@pytest.fixture(scope="module")
def fitted(known):
    params, Q, _ = known
    return MFA(3, 2, max_iter=300, tol=1e-5, random_state=0, psi_floor=1e-6).fit(Q)


@pytest.fixture(scope="module")
def fitted_per_component(known):
    params, Q, _ = known
    return MFA(3, 2, max_iter=300, tol=1e-5, shared_psi=False, random_state=0).fit(Q)


def assert_monotone(model, min_pairs=10):
    h = np.asarray(model.log_likelihood_history_)
    r = np.asarray(model.reseed_history_)
    assert len(h) == len(r) == model.n_iter_
    checked = 0
    for i in range(len(h) - 1):
        if r[i] == 0:
            assert h[i + 1] >= h[i] - 1e-10 * max(1.0, abs(h[i])), (i, h[i], h[i + 1])
            checked += 1
    assert checked >= min_pairs


# -------------------------------------------------------------------- EM


@pytest.mark.parametrize("init", ["paper", "kmeans++"])
@pytest.mark.parametrize("shared", [True, False])
def test_loglik_never_decreases_known_mfa(known, init, shared):
    _, Q, _ = known
    m = MFA(3, 2, max_iter=30, tol=0.0, init=init, shared_psi=shared, random_state=1).fit(Q)
    assert m.n_iter_ == 30 and not m.converged_
    assert_monotone(m, min_pairs=20)


@pytest.mark.parametrize("shared", [True, False])
def test_loglik_never_decreases_realistic_poses(shared):
    Q = realistic_poses(2500)
    m = MFA(8, 3, max_iter=25, tol=0.0, shared_psi=shared, random_state=0).fit(Q)
    assert_monotone(m, min_pairs=15)
    # the constant coordinates sit on the variance floor, nothing went non-finite
    psi = m.psi_ if shared else m.psi_.min(axis=0)
    assert np.all(psi[[6, 7]] == pytest.approx(m.psi_floor))
    assert np.isfinite(m.score(Q))


def real_pose_database():
    """A pose matrix built from the raw data by core.data.dataset, if one exists: the file
    named by POSETRACE_POSES, else the largest cached ``poses-*.npz``."""
    # TODO(prior): once the lead ships a trained default prior / a fixture for a built
    # pose database, use it here instead of looking for a cache.
    dataset = pytest.importorskip(
        "core.data.dataset", reason="TODO(prior): core.data.dataset not written yet"
    )
    candidates = []
    if os.environ.get("POSETRACE_POSES"):
        candidates.append(Path(os.environ["POSETRACE_POSES"]))
    if hasattr(dataset, "cache_dir"):
        cached = Path(dataset.cache_dir()).glob("poses-*.npz")
        # the largest: the cache also holds small sets other tests build
        candidates += sorted(cached, key=lambda p: p.stat().st_size, reverse=True)
    for path in candidates:
        if path.is_file():
            db = dataset.PoseDatabase.load(path)
            train, test = dataset.train_test_split(db)
            if len(train) and len(test):  # the cache also holds small foreign sets
                return dataset, db
    pytest.skip("no pose matrix built from the raw data (posetrace data build, or POSETRACE_POSES)")


def test_real_poses_loglik_never_decreases():
    dataset, db = real_pose_database()
    train, test = dataset.train_test_split(db)
    rng = np.random.default_rng(0)
    Q = db.poses[rng.choice(train, size=min(len(train), 5000), replace=False)]
    m = MFA(10, 5, max_iter=15, tol=0.0, random_state=0).fit(Q)
    assert_monotone(m, min_pairs=5)
    held_out = m.score(db.poses[test[:2000]])
    assert np.isfinite(held_out) and held_out < m.lower_bound_


def test_fit_learns_the_generating_model(known, fitted):
    params, _, Q_test = known
    true_ll = dense_logpdf(params, Q_test).mean()
    assert fitted.score(Q_test) == pytest.approx(true_ll, abs=0.05)
    assert fitted.converged_ and fitted.n_iter_ < 300


def test_converges_and_records_history(known):
    _, Q, _ = known
    seen = []
    m = MFA(3, 2, tol=1e-4, random_state=0, callback=lambda *a: seen.append(a)).fit(Q)
    assert m.converged_ and not m.interrupted_
    assert len(seen) == m.n_iter_
    assert [s[0] for s in seen] == list(range(1, m.n_iter_ + 1))
    assert [s[1] for s in seen] == m.log_likelihood_history_
    assert all(s[2] >= 0 for s in seen)
    assert m.lower_bound_ == m.log_likelihood_history_[-1]


def test_chunking_and_threads_do_not_change_the_result(known):
    _, Q, _ = known
    a = MFA(3, 2, max_iter=8, tol=0, random_state=3, chunk_size=37, n_jobs=2).fit(Q)
    b = MFA(3, 2, max_iter=8, tol=0, random_state=3, chunk_size=100_000, n_jobs=1).fit(Q)
    np.testing.assert_allclose(a.means_, b.means_, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.loadings_, b.loadings_, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.psi_, b.psi_, rtol=1e-9)
    np.testing.assert_allclose(a.log_likelihood_history_, b.log_likelihood_history_, rtol=1e-12)


def test_float32_input_is_accepted(known):
    _, Q, _ = known
    a = MFA(3, 2, max_iter=5, tol=0, random_state=0).fit(Q.astype(np.float32))
    b = MFA(3, 2, max_iter=5, tol=0, random_state=0).fit(Q.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(a.means_, b.means_, rtol=1e-10, atol=1e-10)
    assert a.score_samples(Q[:5].astype(np.float32)).dtype == np.float64


def test_empty_component_is_reseeded(known, monkeypatch):
    _, Q, _ = known
    original = MFA._initialise

    def far_away(self, *args):
        p = original(self, *args)
        p.means[0] += 1e4  # nothing will be near this component
        return p

    monkeypatch.setattr(MFA, "_initialise", far_away)
    m = MFA(3, 2, max_iter=40, tol=1e-6, random_state=0).fit(Q)
    assert m.reseed_history_[0] == 1
    assert np.all(m.weights_ > 0.05)
    assert np.all(np.isfinite(m.means_)) and np.all(np.isfinite(m.loadings_))
    assert np.abs(m.means_).max() < 100
    assert_monotone(m, min_pairs=3)


# ------------------------------------------------------- interrupts / stops


def test_keyboard_interrupt_keeps_last_completed_iteration(known):
    _, Q, _ = known

    def stop_at_3(it, ll, sec):
        if it == 3:
            raise KeyboardInterrupt

    m = MFA(3, 2, max_iter=50, tol=0, random_state=5, n_jobs=1, callback=stop_at_3)
    with pytest.raises(KeyboardInterrupt):
        m.fit(Q)
    ref = MFA(3, 2, max_iter=3, tol=0, random_state=5, n_jobs=1).fit(Q)
    assert m.interrupted_ and m.n_iter_ == 3
    np.testing.assert_array_equal(m.means_, ref.means_)
    np.testing.assert_array_equal(m.psi_, ref.psi_)
    np.testing.assert_array_equal(m.score_samples(Q[:10]), ref.score_samples(Q[:10]))


def test_keyboard_interrupt_inside_e_step(known, monkeypatch):
    _, Q, _ = known
    original = mfa_module._e_step_rows
    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 4:  # the 4th iteration's E-step
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(mfa_module, "_e_step_rows", flaky)
    m = MFA(3, 2, max_iter=50, tol=0, random_state=5, n_jobs=1)
    with pytest.raises(KeyboardInterrupt):
        m.fit(Q)
    monkeypatch.setattr(mfa_module, "_e_step_rows", original)
    ref = MFA(3, 2, max_iter=3, tol=0, random_state=5, n_jobs=1).fit(Q)
    assert m.interrupted_ and m.n_iter_ == 3
    np.testing.assert_array_equal(m.loadings_, ref.loadings_)
    assert m.energy(Q[0]) == ref.energy(Q[0])


@pytest.mark.parametrize("where", ["set_params", "history"])
def test_keyboard_interrupt_while_an_iteration_is_being_stored(known, monkeypatch, where):
    """Ctrl-C between storing an iteration's parameters and its bookkeeping (the
    window where the model and n_iter_ could disagree) leaves them consistent."""
    _, Q, _ = known
    original = MFA._set_params
    calls = []

    def flaky(self, *args, **kwargs):
        calls.append(1)
        if where == "set_params" and len(calls) == 4:  # half-way into storing iteration 3
            self.means_ = None
            raise KeyboardInterrupt
        original(self, *args, **kwargs)
        if where == "history" and len(calls) == 4:  # params of 3 stored, history not yet
            raise KeyboardInterrupt

    monkeypatch.setattr(MFA, "_set_params", flaky)
    m = MFA(3, 2, max_iter=50, tol=0, random_state=5, n_jobs=1)
    with pytest.raises(KeyboardInterrupt):
        m.fit(Q)
    monkeypatch.setattr(MFA, "_set_params", original)
    ref = MFA(3, 2, max_iter=3, tol=0, random_state=5, n_jobs=1).fit(Q)
    assert m.interrupted_ and m.n_iter_ == 3 == len(m.log_likelihood_history_)
    assert m.log_likelihood_history_ == ref.log_likelihood_history_
    assert m.lower_bound_ == ref.lower_bound_
    np.testing.assert_array_equal(m.means_, ref.means_)
    assert m.energy(Q[0]) == ref.energy(Q[0])


def test_callback_returning_false_stops(known):
    _, Q, _ = known
    m = MFA(3, 2, max_iter=50, tol=0, random_state=0, callback=lambda it, ll, s: it < 2).fit(Q)
    assert m.n_iter_ == 2 and m.interrupted_ and not m.converged_


# ------------------------------------------------------------------ density


@pytest.mark.parametrize("model", ["fitted", "fitted_per_component"])
def test_score_samples_matches_dense_evaluation(known, model, request):
    m = request.getfixturevalue(model)
    _, _, Q_test = known
    params = (m.weights_, m.means_, m.loadings_, m.psi_)
    Q = np.concatenate([Q_test[:200], Q_test[:20] * 3.0])  # include far-off poses
    np.testing.assert_allclose(m.score_samples(Q), dense_logpdf(params, Q), rtol=1e-10, atol=1e-8)
    assert m.score(Q) == pytest.approx(dense_logpdf(params, Q).mean(), rel=1e-10)


def test_samples_reproduce_data_mean_and_covariance(known, fitted):
    _, Q, _ = known
    S = fitted.sample(200_000, random_state=0)
    assert S.shape == (200_000, Q.shape[1])
    scale = np.sqrt(np.diag(np.cov(Q, rowvar=False)))
    np.testing.assert_allclose(S.mean(0), Q.mean(0), atol=0.03 * scale.max())
    corr = np.cov(S, rowvar=False) / np.outer(scale, scale)
    np.testing.assert_allclose(corr, np.cov(Q, rowvar=False) / np.outer(scale, scale), atol=0.03)
    assert np.array_equal(S[:10], fitted.sample(200_000, random_state=0)[:10])


# ----------------------------------------------------------------- hot path


def points_to_check(m, Q, rng):
    far = m.means_[0] + 5.0 * rng.normal(size=(3, Q.shape[1]))
    return np.concatenate([Q[:5], m.means_, far])


@pytest.mark.parametrize("model", ["fitted", "fitted_per_component"])
def test_energy_gradient_and_hessian(known, model, request):
    m = request.getfixturevalue(model)
    _, Q, _ = known
    rng = np.random.default_rng(0)
    D = Q.shape[1]
    pts = points_to_check(m, Q, rng)
    scores = m.score_samples(pts)
    gamma = m.predict_proba(pts)
    for q, score, gam in zip(pts, scores, gamma, strict=True):
        E, g, H = m.energy_grad_hess(q)
        assert E == pytest.approx(-score, rel=1e-10, abs=1e-10)
        assert m.energy(q) == pytest.approx(E, rel=1e-13)
        E1, g1 = m.energy_grad(q)
        np.testing.assert_allclose(g1, g, rtol=1e-13)
        h = 1e-5
        fd = np.array([(m.energy(q + h * e) - m.energy(q - h * e)) / (2 * h) for e in np.eye(D)])
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-5 * max(1.0, np.abs(g).max()))
        assert np.array_equal(H, H.T)
        assert np.linalg.eigvalsh(H).min() > 0
        dense = sum(
            gam[k]
            * np.linalg.inv(
                m.loadings_[k] @ m.loadings_[k].T
                + np.diag(m.psi_ if m.psi_.ndim == 1 else m.psi_[k])
            )
            for k in range(len(gam))
        )
        np.testing.assert_allclose(H, dense, rtol=1e-8, atol=1e-10 * np.abs(dense).max())
        assert E >= m.energy_lower_bound_
        # H omits only the negative semidefinite between-component term: H >= true Hessian
        true_h = np.array(
            [
                (m.energy_grad(q + h * e)[1] - m.energy_grad(q - h * e)[1]) / (2 * h)
                for e in np.eye(D)
            ]
        )
        gap = np.linalg.eigvalsh(H - 0.5 * (true_h + true_h.T))
        assert gap.min() >= -1e-4 * np.abs(H).max()


def test_energy_lower_bound_holds_where_it_is_tightest(tmp_path):
    # Two identical components at the same mean: the naive min_k bound would be log 2
    # too high; ours must hold at the common mode, with equality.
    D, d = 4, 1
    path = tmp_path / "twins.npz"
    write_mfa(
        path,
        weights=np.array([0.5, 0.5]),
        means=np.zeros((2, D)),
        loadings=np.full((2, D, d), 0.3),
        psi=np.full(D, 0.2),
    )
    m = MFA.load(path)
    assert m.energy(np.zeros(D)) == pytest.approx(m.energy_lower_bound_, abs=1e-12)
    assert m.energy(np.zeros(D)) >= m.energy_lower_bound_ - 1e-12
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(50, D)) * 0.1:
        assert m.energy(q) >= m.energy_lower_bound_


def test_energy_lower_bound_random_and_modes(fitted, known):
    _, Q, _ = known
    rng = np.random.default_rng(1)
    starts = np.concatenate([fitted.means_, Q[:20]])
    for q in starts:
        # descend towards a mode with a few Newton steps on H, checking as we go
        for _ in range(20):
            E, g, H = fitted.energy_grad_hess(q)
            assert E >= fitted.energy_lower_bound_
            q = q - np.linalg.solve(H, g)
        assert fitted.energy(q) >= fitted.energy_lower_bound_
    for q in rng.normal(size=(100, Q.shape[1])) * 5:
        assert fitted.energy(q) >= fitted.energy_lower_bound_


def test_hot_path_rejects_bad_poses(fitted):
    with pytest.raises(PriorError, match="expected 8 coordinates, got 7"):
        fitted.energy(np.zeros(7))
    with pytest.raises(PriorError, match="coordinate 2 is NaN"):
        q = np.zeros(8)
        q[2] = np.nan
        fitted.energy_grad(q)
    with pytest.raises(PriorError, match="not fitted"):
        MFA().energy(np.zeros(8))


# ------------------------------------------------------------------- files


def write_mfa(path, **arrays):
    base = {
        "format_version": np.array(1),
        "kind": np.array("mfa"),
        "params": np.array("{}"),
        "info": np.array("{}"),
    }
    base.update(arrays)
    np.savez(path, **{k: v for k, v in base.items() if v is not None})


@pytest.mark.parametrize("model", ["fitted", "fitted_per_component"])
def test_save_load_round_trip_is_exact(known, model, request, tmp_path):
    m = request.getfixturevalue(model)
    _, Q, _ = known
    path = tmp_path / "prior.npz"
    m.save(path)
    for loaded in (MFA.load(path), load_prior(path)):
        assert isinstance(loaded, MFA)
        for name in ("weights_", "means_", "loadings_", "psi_"):
            np.testing.assert_array_equal(getattr(loaded, name), getattr(m, name))
        np.testing.assert_array_equal(loaded.score_samples(Q[:50]), m.score_samples(Q[:50]))
        assert loaded.energy_grad_hess(Q[0])[0] == m.energy_grad_hess(Q[0])[0]
        assert loaded.energy_lower_bound_ == m.energy_lower_bound_
        np.testing.assert_array_equal(loaded.log_likelihood_history_, m.log_likelihood_history_)
        assert loaded.n_iter_ == m.n_iter_ and loaded.converged_ == m.converged_
        assert loaded.shared_psi == m.shared_psi and loaded.psi_floor == m.psi_floor
        assert loaded.subspace_ is None
    assert not list(tmp_path.glob("*.tmp"))


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


CORRUPTIONS = {
    "wrong version": (lambda a: a.update(format_version=np.array(2)), "format_version"),
    "wrong kind": (lambda a: a.update(kind=np.array("gmm")), "kind"),
    "missing psi": (lambda a: a.pop("psi"), "psi"),
    "missing weights": (lambda a: a.pop("weights"), "weights"),
    "missing loadings": (lambda a: a.pop("loadings"), "loadings"),
    "missing kind": (lambda a: a.pop("kind"), "kind"),
    "wrong shape means": (lambda a: a.update(means=a["means"][:, :-1]), "means"),
    "wrong shape psi": (lambda a: a.update(psi=a["psi"][:-1]), "psi"),
    "wrong shape weights": (lambda a: a.update(weights=a["weights"][:-1]), "weights"),
    "NaN in means": (lambda a: a["means"].__setitem__((0, 0), np.nan), "means"),
    "inf in loadings": (lambda a: a["loadings"].__setitem__((0, 0, 0), np.inf), "loadings"),
    "zero psi": (lambda a: a["psi"].__setitem__(0, 0.0), "psi"),
    "negative weight": (lambda a: a["weights"].__setitem__(0, -0.1), "weights"),
    "weights not summing to 1": (lambda a: a.update(weights=a["weights"] * 0.9), "weights"),
    "float32 means": (lambda a: a.update(means=a["means"].astype(np.float32)), "means"),
    "bad json": (lambda a: a.update(params=np.array("{not json")), "params"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_edited_files_are_rejected(fitted, tmp_path, case):
    path = tmp_path / "prior.npz"
    fitted.save(path)
    arrays = _arrays(path)
    edit, name = CORRUPTIONS[case]
    edit(arrays)
    np.savez(path, **arrays)
    with pytest.raises(ModelFormatError) as err:
        MFA.load(path)
    assert str(path) in str(err.value) and name in str(err.value)
    if case != "wrong kind":
        with pytest.raises(ModelFormatError):
            load_prior(path)


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_file_is_rejected(fitted, tmp_path, keep):
    path = tmp_path / "prior.npz"
    fitted.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ModelFormatError, match=str(path).replace("\\", "\\\\")):
        load_prior(path)


def test_flipped_byte_and_garbage_are_rejected(fitted, tmp_path):
    path = tmp_path / "prior.npz"
    fitted.save(path)
    data = bytearray(path.read_bytes())
    arrays = _arrays(path)
    # flip a byte inside the stored means (the zip CRC catches it)
    offset = bytes(data).find(arrays["means"].tobytes()[:16])
    assert offset > 0
    data[offset + 3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelFormatError):
        MFA.load(path)
    path.write_bytes(b"this is not a model")
    with pytest.raises(ModelFormatError):
        MFA.load(path)
    with pytest.raises(ModelFormatError, match="not found"):
        MFA.load(tmp_path / "missing.npz")
    np.save(tmp_path / "plain.npy", np.zeros(3))
    with pytest.raises(ModelFormatError, match="not an .npz"):
        load_prior(tmp_path / "plain.npy")
    with pytest.raises(ModelFormatError, match="folder"):
        load_prior(tmp_path)


# --------------------------------------------------------------- bad input


def test_bad_training_input(known):
    _, Q, _ = known
    bad = Q.copy()
    bad[17, 3] = np.nan
    with pytest.raises(PriorError, match="row 17 contains NaN"):
        MFA(3, 2).fit(bad)
    bad[17, 3] = np.inf
    with pytest.raises(PriorError, match="row 17 contains inf"):
        MFA(3, 2).fit(bad)
    with pytest.raises(PriorError, match="3 components need at least 3 poses, got 2"):
        MFA(3, 2).fit(Q[:2])
    with pytest.raises(PriorError, match="2-D"):
        MFA(3, 2).fit(Q[0])
    with pytest.raises(PriorError, match="0 rows"):
        MFA(3, 2).fit(Q[:0])
    with pytest.raises(PriorError, match="numbers"):
        MFA(3, 2).fit(np.array([["a"] * 8] * 10))
    with pytest.raises(PriorError, match="n_factors"):
        MFA(3, 8).fit(Q)
    with pytest.raises(PriorError, match="init"):
        MFA(3, 2, init="random").fit(Q)
    with pytest.raises(PriorError, match="max_iter"):
        MFA(3, 2, max_iter=0).fit(Q)
    with pytest.raises(PriorError, match="psi_floor"):
        MFA(3, 2, psi_floor=0.0).fit(Q)


def test_bad_query_input(fitted, known):
    _, Q, _ = known
    with pytest.raises(PriorError, match="expected 8 coordinates, got 7"):
        fitted.score_samples(Q[:, :7])
    bad = Q[:20].copy()
    bad[4, 0] = np.nan
    with pytest.raises(PriorError, match="row 4 contains NaN"):
        fitted.score(bad)
    with pytest.raises(PriorError, match="non-negative integer"):
        fitted.sample(-1)


# --------------------------------------------------------------- benchmark


def test_bench_train_command_prints_rows(capsys):
    import argparse
    import json

    from core.cli import prior_bench

    parser = argparse.ArgumentParser()
    commands = parser.add_subparsers()
    bench = commands.add_parser("bench").add_subparsers()
    prior_bench.register(commands, bench)
    args = parser.parse_args(
        "bench train --json --sizes 300 600 --components 4 --factors 2 --iters 2".split()
    )
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["n"] for r in out["rows"]] == [300, 600]
    for row in out["rows"]:
        assert row["seconds_per_iteration"] > 0 and len(row["iteration_seconds"]) == 2
    bad = parser.parse_args("bench train --sizes 3 --components 4".split())
    with pytest.raises(PriorError, match="size"):
        bad.func(bad)
