"""Baseline pose priors (PCA, PPCA, GMM) and the interface shared by every prior."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from core.errors import ModelFormatError, PriorError
from core.prior import GMM, MFA, PCA, PPCA, load_prior


def low_rank_data(n=2000, D=10, m=3, seed=0):
    """Correlated Gaussian data: m strong directions plus small isotropic noise."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, D)) * np.array([3.0, 2.0, 1.0])[:m, None]
    return rng.normal(size=(n, m)) @ A + 0.2 * rng.normal(size=(n, D)) + rng.normal(size=D)


def clustered_data(n=2000, D=6, seed=0):
    rng = np.random.default_rng(seed)
    centers = rng.normal(size=(3, D)) * 4
    k = rng.integers(0, 3, size=n)
    mix = rng.normal(size=(3, D, D)) * 0.5
    return centers[k] + np.einsum("nd,nde->ne", rng.normal(size=(n, D)), mix[k])


@pytest.fixture(scope="module")
def data():
    return low_rank_data(), low_rank_data(500, seed=1)


@pytest.fixture(scope="module")
def ppca(data):
    return PPCA(3).fit(data[0])


@pytest.fixture(scope="module")
def pca(data):
    return PCA(3).fit(data[0])


@pytest.fixture(scope="module")
def gmm():
    return GMM(3, random_state=0).fit(clustered_data())


@pytest.fixture(scope="module")
def mfa():
    return MFA(3, 2, max_iter=20, random_state=0).fit(clustered_data())


def check_hot_path(prior, points, rtol_fd=1e-5):
    """energy == -score_samples, gradient == central differences, H symmetric PSD,
    energy >= energy_lower_bound_."""
    scores = prior.score_samples(points)
    D = points.shape[1]
    for q, score in zip(points, scores, strict=True):
        E, g, H = prior.energy_grad_hess(q)
        assert E == pytest.approx(-score, rel=1e-10, abs=1e-10)
        assert prior.energy(q) == pytest.approx(E, rel=1e-13, abs=1e-13)
        np.testing.assert_allclose(prior.energy_grad(q)[1], g, rtol=1e-12, atol=1e-14)
        h = 1e-5
        fd = np.array(
            [(prior.energy(q + h * e) - prior.energy(q - h * e)) / (2 * h) for e in np.eye(D)]
        )
        np.testing.assert_allclose(g, fd, rtol=rtol_fd, atol=rtol_fd * max(1.0, np.abs(g).max()))
        assert H.shape == (D, D) and np.array_equal(H, H.T)
        assert np.linalg.eigvalsh(H).min() >= -1e-12 * max(1.0, np.abs(H).max())
        assert E >= prior.energy_lower_bound_


# --------------------------------------------------------------------- PPCA


def test_ppca_matches_dense_gaussian_and_sklearn(ppca, data):
    from sklearn.decomposition import PCA as SkPCA

    Q, Qt = data
    cov = ppca.loadings_ @ ppca.loadings_.T + ppca.noise_variance_ * np.eye(Q.shape[1])
    np.testing.assert_allclose(
        ppca.score_samples(Qt), multivariate_normal(ppca.mean_, cov).logpdf(Qt), rtol=1e-10
    )
    # scikit-learn's PCA density is the same Tipping & Bishop model, fitted with the
    # unbiased (N - 1) covariance where we use the maximum-likelihood one (N)
    sk = SkPCA(3).fit(Q)
    N = len(Q)
    np.testing.assert_allclose(sk.get_covariance(), cov * N / (N - 1), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(ppca.precision_, np.linalg.inv(cov), rtol=1e-8, atol=1e-10)


def test_ppca_hot_path_and_bound(ppca, data):
    Q, Qt = data
    check_hot_path(ppca, np.concatenate([Qt[:5], ppca.mean_[None], Qt[:3] * 4]))
    # for a single Gaussian the bound is attained at the mean
    assert ppca.energy(ppca.mean_) == pytest.approx(ppca.energy_lower_bound_, abs=1e-12)
    np.testing.assert_allclose(ppca.energy_grad_hess(Qt[0])[2], ppca.precision_)


def test_ppca_subspace_and_component_choice(data):
    Q, _ = data
    m = PPCA(0.95).fit(Q)
    mean, U = m.subspace_
    assert U.shape == (Q.shape[1], m.n_components_)
    np.testing.assert_allclose(U.T @ U, np.eye(m.n_components_), atol=1e-12)
    lam = np.linalg.eigvalsh(np.cov(Q, rowvar=False, bias=True))[::-1]
    expected = int(np.searchsorted(np.cumsum(lam) / lam.sum(), 0.95) + 1)
    assert m.n_components_ == expected
    assert PPCA(1.0).fit(Q).n_components_ == Q.shape[1] - 1  # needs a noise variance


def test_ppca_samples_reproduce_covariance(ppca, data):
    Q, _ = data
    S = ppca.sample(100_000, random_state=0)
    np.testing.assert_allclose(S.mean(0), Q.mean(0), atol=0.05)
    np.testing.assert_allclose(np.cov(S, rowvar=False), np.cov(Q, rowvar=False), atol=0.15)


# ---------------------------------------------------------------------- PCA


def test_pca_is_a_flat_prior_on_its_subspace(pca, data):
    Q, Qt = data
    mean, U = pca.subspace_
    c = np.random.default_rng(0).normal(size=(20, 3)) * 5
    inside = mean + c @ U.T
    assert np.all(pca.score_samples(inside) == 0.0)
    assert np.all(pca.score_samples(Qt) == -np.inf)  # held-out poses are off the subspace
    for q in inside[:5]:
        E, g, H = pca.energy_grad_hess(q)
        assert E == 0.0 and not g.any() and not H.any()
    with pytest.raises(PriorError, match="away from the PCA subspace"):
        pca.energy(Qt[0])
    assert pca.energy_lower_bound_ == 0.0
    S = pca.sample(1000, random_state=0)
    assert np.all(pca.score_samples(S) == 0.0)


def test_pca_component_choice(data):
    Q, _ = data
    full = PCA(1.0).fit(Q)
    assert full.n_components_ == Q.shape[1]
    assert np.all(full.score_samples(Q) == 0.0)
    m = PCA(0.9).fit(Q)
    assert m.explained_variance_ratio_.sum() >= 0.9
    assert m.explained_variance_ratio_[:-1].sum() < 0.9
    with pytest.raises(PriorError, match="n_components"):
        PCA(0).fit(Q)
    with pytest.raises(PriorError, match="n_components"):
        PCA(1.5).fit(Q)
    with pytest.raises(PriorError, match="n_components"):
        PPCA(Q.shape[1]).fit(Q)


# ---------------------------------------------------------------------- GMM


def test_gmm_matches_dense_mixture(gmm):
    Q = clustered_data(300, seed=2)
    cols = [
        np.log(gmm.weights_[k]) + multivariate_normal(gmm.means_[k], gmm.covariances_[k]).logpdf(Q)
        for k in range(3)
    ]
    np.testing.assert_allclose(gmm.score_samples(Q), logsumexp(np.stack(cols, 1), 1), rtol=1e-10)


def test_gmm_hot_path(gmm):
    Q = clustered_data(5, seed=3)
    pts = np.concatenate([Q, gmm.means_, gmm.means_[:1] + 6.0])
    check_hot_path(gmm, pts)
    gamma = gmm.predict_proba(pts)
    for q, gam in zip(pts, gamma, strict=True):
        H = gmm.energy_grad_hess(q)[2]
        dense = np.einsum("k,kij->ij", gam, np.linalg.inv(gmm.covariances_))
        np.testing.assert_allclose(H, dense, rtol=1e-7, atol=1e-9 * np.abs(dense).max())


def test_gmm_samples_reproduce_covariance(gmm):
    Q = clustered_data()
    S = gmm.sample(100_000, random_state=0)
    np.testing.assert_allclose(S.mean(0), Q.mean(0), atol=0.1)
    np.testing.assert_allclose(np.cov(S, rowvar=False), np.cov(Q, rowvar=False), atol=0.3)


def test_mfa_passes_the_shared_checks(mfa):
    Q = clustered_data(5, seed=4)
    check_hot_path(mfa, np.concatenate([Q, mfa.means_]))


# ------------------------------------------------------------- every prior

PRIORS = ["pca", "ppca", "gmm", "mfa"]


def query_points(prior, request):
    Q = low_rank_data(50, seed=9) if isinstance(prior, PCA | PPCA) else clustered_data(50, seed=9)
    if isinstance(prior, PCA):
        mean, U = prior.subspace_
        Q = mean + ((Q - mean) @ U) @ U.T
    return Q


@pytest.mark.parametrize("name", PRIORS)
def test_save_load_round_trip(name, request, tmp_path):
    prior = request.getfixturevalue(name)
    Q = query_points(prior, request)
    path = tmp_path / f"{name}.npz"
    prior.save(path)
    for loaded in (type(prior).load(path), load_prior(path)):
        assert type(loaded) is type(prior)
        np.testing.assert_array_equal(loaded.score_samples(Q), prior.score_samples(Q))
        E, g, H = loaded.energy_grad_hess(Q[0])
        E0, g0, H0 = prior.energy_grad_hess(Q[0])
        assert E == E0 and np.array_equal(g, g0) and np.array_equal(H, H0)
        assert loaded.energy_lower_bound_ == prior.energy_lower_bound_
        assert loaded.n_features_in_ == prior.n_features_in_
        if prior.subspace_ is None:
            assert loaded.subspace_ is None
        else:
            for a, b in zip(loaded.subspace_, prior.subspace_, strict=True):
                np.testing.assert_array_equal(a, b)


def _edit(path, change):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    np.savez(path, **arrays)


@pytest.mark.parametrize("name", PRIORS)
def test_broken_files_are_rejected(name, request, tmp_path):
    prior = request.getfixturevalue(name)
    path = tmp_path / f"{name}.npz"
    model_arrays = sorted(prior._to_arrays())
    cases = [
        ("format_version", lambda a: a.update(format_version=np.array(99))),
        ("kind", lambda a: a.pop("kind")),
    ]
    for arr in model_arrays:
        cases.append((arr, lambda a, arr=arr: a.pop(arr)))
        cases.append((arr, lambda a, arr=arr: a.update({arr: np.full(a[arr].shape, np.nan)})))
        cases.append((arr, lambda a, arr=arr: a.update({arr: a[arr][..., None]})))
    for expect, change in cases:
        prior.save(path)
        _edit(path, change)
        with pytest.raises(ModelFormatError) as err:
            load_prior(path)
        assert str(path) in str(err.value) and expect in str(err.value), (expect, str(err.value))
    prior.save(path)
    data = path.read_bytes()
    for keep in (0, 30, len(data) // 2, len(data) - 10):
        path.write_bytes(data[:keep])
        with pytest.raises(ModelFormatError, match="truncated or corrupt"):
            load_prior(path)


def test_loader_checks_specific_to_each_prior(ppca, gmm, tmp_path):
    path = tmp_path / "m.npz"
    ppca.save(path)
    _edit(path, lambda a: a.update(components=a["components"] * 2))
    with pytest.raises(ModelFormatError, match="orthonormal"):
        PPCA.load(path)
    ppca.save(path)
    _edit(path, lambda a: a.update(noise_variance=np.array(-1.0)))
    with pytest.raises(ModelFormatError, match="noise_variance"):
        PPCA.load(path)
    gmm.save(path)

    def lower(a):
        a["precisions_cholesky"][0, 2, 0] = 0.5

    _edit(path, lower)
    with pytest.raises(ModelFormatError, match="upper-triangular"):
        GMM.load(path)
    gmm.save(path)
    _edit(path, lambda a: a.update(weights=a["weights"][::-1] * 1.01))
    with pytest.raises(ModelFormatError, match="weights"):
        GMM.load(path)
    gmm.save(path)
    with pytest.raises(ModelFormatError, match="expected 'ppca'"):
        PPCA.load(path)


@pytest.mark.parametrize("cls", [PCA, PPCA, GMM, MFA])
def test_bad_inputs(cls):
    Q = clustered_data(200)
    bad = Q.copy()
    bad[17, 1] = np.nan
    kw = {"n_components": 2}
    with pytest.raises(PriorError, match="row 17 contains NaN"):
        cls(**kw).fit(bad)
    bad[17, 1] = -np.inf
    with pytest.raises(PriorError, match="row 17 contains inf"):
        cls(**kw).fit(bad)
    with pytest.raises(PriorError, match="2-D"):
        cls(**kw).fit(Q[0])
    prior = cls(**kw).fit(Q)
    with pytest.raises(PriorError, match="expected 6 coordinates, got 5"):
        prior.score_samples(Q[:, :5])
    with pytest.raises(PriorError, match="expected 6 coordinates, got 7"):
        prior.energy(np.zeros(7))
    with pytest.raises(PriorError, match="not fitted"):
        cls(**kw).energy(np.zeros(6))
    if cls in (GMM, MFA):
        with pytest.raises(PriorError, match="need at least 5 poses, got 4"):
            cls(n_components=5).fit(Q[:4])


def test_pca_of_identical_poses_saves_and_loads(tmp_path):
    m = PCA().fit(np.ones((10, 4)))
    m.save(tmp_path / "c.npz")
    back = load_prior(tmp_path / "c.npz")
    assert back.total_variance_ == 0.0
    np.testing.assert_array_equal(back.mean_, m.mean_)
