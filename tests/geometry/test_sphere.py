import numpy as np
import pytest
import torch
from scipy.optimize import minimize
from scipy.stats import vonmises_fisher

from vitacman.geometry import exp_map, frechet_mean_s2, geodesic_distance, log_map


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def geodesic_cost(mu, dirs, w=None):
    w = np.ones(len(dirs)) if w is None else w
    return float(w @ np.arccos(np.clip(dirs @ mu, -1, 1)) ** 2 / w.sum())


def brute_force_frechet(dirs, w=None):
    """Minimise the geodesic cost over (theta, phi) with Nelder-Mead from many starts."""
    def cost(angles):
        th, ph = angles
        return geodesic_cost(np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph),
                                       np.cos(th)]), dirs, w)

    best = None
    for th in np.linspace(0.2, np.pi - 0.2, 6):
        for ph in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            res = minimize(cost, [th, ph], method="Nelder-Mead",
                           options={"xatol": 1e-12, "fatol": 1e-15, "maxiter": 4000})
            if best is None or res.fun < best.fun:
                best = res
    th, ph = best.x
    return np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]), best.fun


def test_geodesic_distance_log_exp_roundtrip(rng):
    a, b = unit(rng.normal(size=(100, 3))), unit(rng.normal(size=(100, 3)))
    d = geodesic_distance(a, b)
    np.testing.assert_allclose(d, np.arccos(np.clip((a * b).sum(1), -1, 1)), atol=1e-7)
    v = log_map(a, b)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), d, atol=1e-12)
    np.testing.assert_allclose((v * a).sum(1), 0.0, atol=1e-12)  # tangent at a
    np.testing.assert_allclose(exp_map(a, v), b, atol=1e-12)
    assert geodesic_distance(np.array([0, 0, 1.0]), np.array([0, 1e-9, 1.0])) == pytest.approx(1e-9)


def test_frechet_mean_is_the_geodesic_minimiser(rng):
    mu = unit([1.0, 2.0, 2.0])
    for kappa in (2.0, 20.0):
        dirs = vonmises_fisher(mu, kappa).rvs(40, random_state=rng)
        w = rng.uniform(0.2, 1.0, size=40)
        got = frechet_mean_s2(dirs, w)
        ref, ref_cost = brute_force_frechet(dirs, w)
        assert got.valid
        assert geodesic_cost(got.mean, dirs, w) <= ref_cost + 1e-12
        assert geodesic_distance(got.mean, ref) < 1e-5
        # stationarity: the Riemannian gradient vanishes to the stated tolerance
        grad = (w[:, None] * log_map(got.mean[None], dirs)).sum(0) / w.sum()
        assert np.linalg.norm(grad) < 1e-10


def test_frechet_beats_normalised_arithmetic_mean_on_skewed_sets(rng):
    # A tight cluster plus a far, one-sided tail: the arithmetic mean is pulled differently
    # from the geodesic minimiser, so its geodesic cost is strictly worse.
    for trial in range(5):
        core = vonmises_fisher(unit([0, 0, 1.0]), 200.0).rvs(60, random_state=rng)
        tail = vonmises_fisher(unit([1.0, 0.0, 0.3]), 30.0).rvs(15, random_state=rng)
        dirs = np.r_[core, tail]
        arith = unit(dirs.mean(0))
        got = frechet_mean_s2(dirs)
        assert got.valid
        assert geodesic_cost(got.mean, dirs) < geodesic_cost(arith, dirs) - 1e-4, trial


def test_batched_equals_one_by_one(rng):
    dirs = unit(rng.normal(size=(6, 30, 3)) + [0, 0, 2.0])
    batched = frechet_mean_s2(dirs)
    for b in range(6):
        single = frechet_mean_s2(dirs[b])
        np.testing.assert_allclose(batched.mean[b], single.mean, atol=1e-12)
    assert batched.valid.all()


def test_invalid_inputs_give_clear_invalid_results():
    z = np.array([0, 0, 1.0])
    antipodal = frechet_mean_s2(np.stack([z, -z]))
    assert not antipodal.valid and np.allclose(antipodal.mean, 0)
    equator = np.array([[1, 0, 0], [-0.5, np.sqrt(3) / 2, 0], [-0.5, -np.sqrt(3) / 2, 0]])
    assert not frechet_mean_s2(equator).valid  # balanced: no unique mean
    assert not frechet_mean_s2(np.zeros((0, 3))).valid  # empty
    assert not frechet_mean_s2(np.zeros((4, 3))).valid  # only zero vectors
    assert not frechet_mean_s2(np.eye(3), np.zeros(3)).valid  # zero weights
    one = frechet_mean_s2(z[None])
    assert one.valid and np.allclose(one.mean, z)
    with pytest.raises(ValueError, match="N, 3"):
        frechet_mean_s2(np.zeros(3))


def test_nan_directions_are_ignored_and_torch_works():
    dirs = torch.tensor([[0.0, 0.0, 1.0], [float("nan"), 0.0, 0.0], [0.0, 0.1, 1.0]])
    out = frechet_mean_s2(dirs)
    assert isinstance(out.mean, torch.Tensor) and bool(out.valid)
    half = np.arctan(0.1) / 2  # the geodesic midpoint of the two valid directions
    expected = torch.tensor([0.0, np.sin(half), np.cos(half)], dtype=torch.float64)
    assert float(geodesic_distance(out.mean.double(), expected)) < 1e-6
