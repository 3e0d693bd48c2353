import numpy as np
import pytest
from scipy import stats
from scipy.stats import vonmises_fisher

from vitacman.geometry import (
    fit_vmf,
    geodesic_distance,
    kappa_from_resultant,
    mean_resultant_length,
    sample_vmf,
    vmf_log_density,
)

MU = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
N = 4000


@pytest.mark.parametrize("kappa", [1.0, 10.0, 100.0, 1000.0])
def test_fit_agrees_with_truth_and_scipy(kappa):
    x = vonmises_fisher(MU, kappa).rvs(N, random_state=np.random.default_rng(int(kappa)))
    ref_mu, ref_kappa = vonmises_fisher.fit(x)
    # Mean direction: the angular standard error is ~ 1 / sqrt(kappa N) rad.
    stderr = 1.0 / np.sqrt(kappa * N)
    for kappa_estimator in ("stein", "mle"):
        fit = fit_vmf(x, kappa_estimator=kappa_estimator)
        assert fit.valid
        assert geodesic_distance(fit.mu, MU) < 5 * stderr
        assert geodesic_distance(fit.mu, ref_mu) < 5 * stderr
        # kappa: relative standard error ~ 1/sqrt(N) for large kappa, larger for kappa ~ 1
        assert abs(fit.kappa / kappa - 1) < 0.08
        assert abs(fit.kappa / ref_kappa - 1) < 0.06
    mle = fit_vmf(x, kappa_estimator="mle", mean_estimator="mle")
    np.testing.assert_allclose(mle.mu, ref_mu, atol=1e-10)  # the same estimator as scipy's
    assert mle.kappa == pytest.approx(ref_kappa, rel=1e-8)


def test_a3_and_its_inverse():
    k = np.array([1e-6, 1e-3, 0.5, 1.0, 10.0, 1e3, 1e6])
    r = mean_resultant_length(k)
    # reference: the closed form, and its Taylor series where the closed form cancels
    ref = np.where(k < 1e-2, k / 3 - k**3 / 45 + 2 * k**5 / 945, 1 / np.tanh(k) - 1 / k)
    np.testing.assert_allclose(r, ref, rtol=1e-9)
    np.testing.assert_allclose(kappa_from_resultant(r), k, rtol=1e-6)


def test_log_density_matches_scipy_and_integrates_to_one(rng):
    for kappa in (0.0, 0.5, 5.0, 500.0):
        x = vonmises_fisher(MU, max(kappa, 1e-9)).rvs(20, random_state=rng)
        ref = vonmises_fisher(MU, max(kappa, 1e-12)).logpdf(x)
        np.testing.assert_allclose(vmf_log_density(x, MU, kappa), ref, atol=1e-9)
    # Monte-Carlo integral over the sphere: E_uniform[p] * 4 pi = 1
    u = rng.normal(size=(200000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    integral = np.exp(vmf_log_density(u, MU, 5.0)).mean() * 4 * np.pi
    assert integral == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("kappa", [0.0, 3.0, 300.0])
def test_sampler_follows_the_distribution(kappa):
    import torch

    x = sample_vmf(MU, kappa, 20000, generator=torch.Generator().manual_seed(7))
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-12)
    # w = mu.x has density ~ exp(kappa w) on [-1, 1]: compare its CDF with a KS test.
    w = x @ MU
    if kappa == 0.0:
        cdf = lambda t: (t + 1) / 2  # noqa: E731
    else:
        cdf = lambda t: np.expm1(kappa * (t + 1)) / np.expm1(2 * kappa)  # noqa: E731
    assert stats.kstest(w, cdf).pvalue > 1e-3
    # the azimuth around mu is uniform: the tangential mean vanishes
    tangential = x - w[:, None] * MU
    assert np.linalg.norm(tangential.mean(0)) < 0.03
    if kappa > 0:
        _, ref_kappa = vonmises_fisher.fit(x)
        assert ref_kappa == pytest.approx(kappa, rel=0.05)


def test_degenerate_fits():
    same = np.tile(MU, (10, 1))
    fit = fit_vmf(same)
    assert fit.valid and fit.kappa >= 1e9
    assert not fit_vmf(np.stack([MU, -MU])).valid
    with pytest.raises(ValueError, match="kappa_estimator"):
        fit_vmf(same, kappa_estimator="bogus")
