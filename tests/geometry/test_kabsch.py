import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from vitacman.geometry import kabsch, kabsch_flow, kabsch_flow_neighbourhoods, knn_indices


def svd_kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None):
    """Textbook SVD Kabsch with the reflection fix, one problem at a time (the reference)."""
    w = np.ones(len(src)) if w is None else w
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = ((src - cs) * w[:, None]).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle of Ra^T Rb in radians (via quaternions: accurate near zero, unlike arccos)."""
    rel = np.swapaxes(Ra, -1, -2) @ Rb
    return Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude().reshape(rel.shape[:-2])


def test_recovers_random_transforms_from_noisy_correspondences(rng):
    batch, k, sigma = 300, 100, 0.01
    R_true = Rotation.random(batch, random_state=1).as_matrix()
    t_true = rng.normal(size=(batch, 3))
    src = rng.normal(size=(batch, k, 3))
    dst = np.einsum("bij,bkj->bki", R_true, src) + t_true[:, None] + rng.normal(
        scale=sigma, size=(batch, k, 3)
    )
    fit = kabsch(src, dst)
    assert fit.valid.all()
    err = rotation_angle(fit.R, R_true)
    # Rotation error scales as sigma / (spread * sqrt(K)) = 1e-3 rad here.
    assert np.median(err) < 2e-3 and err.max() < 6e-3
    assert np.median(np.linalg.norm(fit.t - t_true, axis=1)) < 4 * sigma / np.sqrt(k) * np.sqrt(3)
    np.testing.assert_allclose(np.linalg.det(fit.R), 1.0, atol=1e-12)
    for b in range(0, batch, 37):  # the optimum itself equals the SVD solution
        R_ref, t_ref = svd_kabsch(src[b], dst[b])
        np.testing.assert_allclose(fit.R[b], R_ref, atol=1e-10)
        np.testing.assert_allclose(fit.t[b], t_ref, atol=1e-10)


def test_matches_scipy_align_vectors_with_weights(rng):
    for trial in range(20):
        a = rng.normal(size=(12, 3))
        b = rng.normal(size=(12, 3))  # unrelated sets: a genuinely hard alignment
        w = rng.uniform(0.1, 2.0, size=12)
        a -= (w / w.sum()) @ a
        b -= (w / w.sum()) @ b
        # align_vectors(a, b) finds R minimising sum w |a_i - R b_i|^2: src = b, dst = a.
        ref, _ = Rotation.align_vectors(a, b, weights=w)
        fit = kabsch(b, a, w)
        assert fit.valid
        assert rotation_angle(fit.R, ref.as_matrix()) < 1e-10, trial
        np.testing.assert_allclose(fit.t, 0.0, atol=1e-10)


def test_reflected_target_gives_the_best_proper_rotation(rng):
    src = rng.normal(size=(8, 3))
    dst = src * np.array([-1.0, 1.0, 1.0])
    fit = kabsch(src, dst)
    R_ref, t_ref = svd_kabsch(src, dst)
    assert fit.valid
    assert np.linalg.det(fit.R) == pytest.approx(1.0)
    np.testing.assert_allclose(fit.R, R_ref, atol=1e-9)
    np.testing.assert_allclose(fit.t, t_ref, atol=1e-9)


def test_coplanar_points_are_exact(rng):
    src = np.c_[rng.normal(size=(6, 2)), np.zeros(6)]
    R = Rotation.random(random_state=3).as_matrix()
    fit = kabsch(src, src @ R.T + [1.0, 2.0, 3.0])
    assert fit.valid
    np.testing.assert_allclose(fit.R, R, atol=1e-12)


def test_degenerate_elements_are_flagged_not_nan(rng):
    good = rng.normal(size=(5, 3))
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    two_points = np.array([[0.0, 0, 0]] * 3 + [[1.0, 1, 1]] * 2)
    coincident = np.ones((5, 3))
    with_nan = good.copy()
    with_nan[2, 1] = np.nan
    src = np.stack([good, line, two_points, coincident, with_nan])
    dst = src + 0.5
    fit = kabsch(src, dst)
    np.testing.assert_array_equal(fit.valid, [True, False, False, False, False])
    assert np.isfinite(fit.R).all() and np.isfinite(fit.t).all()
    np.testing.assert_allclose(fit.R[1:], np.broadcast_to(np.eye(3), (4, 3, 3)))
    np.testing.assert_allclose(fit.t[1:], 0.0)
    np.testing.assert_allclose(fit.R[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(fit.t[0], 0.5, atol=1e-12)


def test_weights_zero_and_negative_are_invalid(rng):
    src = rng.normal(size=(2, 6, 3))
    w = np.ones((2, 6))
    w[0] = 0.0
    w[1, 0] = -1.0
    assert not kabsch(src, src, w).valid.any()


def test_zero_weights_drop_outliers(rng):
    src = rng.normal(size=(10, 3))
    R = Rotation.random(random_state=5).as_matrix()
    dst = src @ R.T
    dst[:3] += 10.0  # outliers
    w = np.r_[np.zeros(3), np.ones(7)]
    np.testing.assert_allclose(kabsch(src, dst, w).R, R, atol=1e-12)


def test_small_point_sets_and_bad_shapes(rng):
    assert not kabsch(np.zeros((1, 3)), np.zeros((1, 3))).valid
    assert not kabsch(np.zeros((0, 3)), np.zeros((0, 3))).valid
    with pytest.raises(ValueError, match="K, 3"):
        kabsch(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="weights"):
        kabsch(np.zeros((4, 3)), np.zeros((4, 3)), np.ones(3))


def test_flow_form_keeps_tiny_rotations_accurate(rng):
    # Neighbourhoods 1 cm across, 1 m from the origin, turned by 1e-6 rad: the rotation must
    # come back to ~1e-6 relative accuracy from the displacements.
    src = 1.0 + 0.01 * rng.normal(size=(50, 16, 3))
    rotvec = rng.normal(size=(50, 3))
    rotvec *= 1e-6 / np.linalg.norm(rotvec, axis=1, keepdims=True)
    R = Rotation.from_rotvec(rotvec).as_matrix()
    flow = np.einsum("bij,bkj->bki", R - np.eye(3), src)
    fit = kabsch_flow(src, flow)
    got = Rotation.from_matrix(fit.R).as_rotvec()
    np.testing.assert_allclose(got, rotvec, rtol=0, atol=1e-12)
    same = kabsch(src, src + flow)
    np.testing.assert_allclose(same.R, fit.R, atol=1e-9)


def test_neighbourhood_fits_from_sparse_moments_equal_the_gathered_fits(rng):
    """kabsch_flow_neighbourhoods(points, flow, idx) is kabsch_flow(points[idx], flow[idx]) to
    rounding, degenerate neighbourhoods (a line, one point repeated, a NaN) included, and keeps
    a 1e-6 rad rotation of 1 cm neighbourhoods 1 m away to 1e-12."""
    points = rng.uniform([-0.25, -0.4, 1.1], [0.25, 0.4, 1.3], size=(2000, 3))
    rotvec = rng.normal(size=3) * 0.05
    motion = Rotation.from_rotvec(rotvec).as_matrix()
    flow = points @ (motion - np.eye(3)).T + 0.01 + rng.normal(0, 5e-4, points.shape)
    line = np.outer(np.linspace(0, 0.01, 8), [1.0, 2.0, 3.0]) + 1.0
    extra = np.r_[line, np.full((8, 3), 1.05), points[:7], [[np.nan, 1.0, 1.0]]]
    points, flow = np.r_[points, extra], np.r_[flow, np.zeros_like(extra)]
    n = 2000
    for k in (16, 128):
        idx = np.r_[knn_indices(points[:n], k), [np.resize(n + np.arange(8), k),
                                                  np.resize(n + 8 + np.arange(8), k),
                                                  np.resize(n + 16 + np.arange(8), k)]]
        new = kabsch_flow_neighbourhoods(points, flow, idx)
        old = kabsch_flow(points[idx], flow[idx])
        np.testing.assert_array_equal(new.valid, old.valid)
        assert new.valid[:n].all() and not new.valid[n:].any()
        np.testing.assert_allclose(new.R, old.R, rtol=0, atol=1e-10)
        np.testing.assert_allclose(new.t, old.t, rtol=0, atol=1e-10)
    clusters = 1.0 + 0.01 * rng.normal(size=(50, 16, 3))
    tiny = rng.normal(size=(50, 3))
    tiny *= 1e-6 / np.linalg.norm(tiny, axis=1, keepdims=True)
    R = Rotation.from_rotvec(tiny).as_matrix()
    moved = np.einsum("bij,bkj->bki", R - np.eye(3), clusters)
    fit = kabsch_flow_neighbourhoods(clusters.reshape(-1, 3), moved.reshape(-1, 3),
                                     np.arange(800).reshape(50, 16))
    np.testing.assert_allclose(Rotation.from_matrix(fit.R).as_rotvec(), tiny, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="indices into the 800 points"):
        kabsch_flow_neighbourhoods(clusters.reshape(-1, 3), clusters.reshape(-1, 3),
                                   np.array([[0, 1, 800]]))


def test_torch_in_torch_out_batched_shapes(rng):
    src = torch.randn(4, 7, 10, 3, dtype=torch.float32)
    R = torch.from_numpy(Rotation.random(28, random_state=2).as_matrix()).float()
    R = R.reshape(4, 7, 3, 3)
    fit = kabsch(src, src @ R.transpose(-1, -2))
    assert isinstance(fit.R, torch.Tensor) and fit.R.dtype == torch.float32
    assert fit.R.shape == (4, 7, 3, 3) and fit.t.shape == (4, 7, 3) and fit.valid.shape == (4, 7)
    torch.testing.assert_close(fit.R, R, atol=1e-5, rtol=0)


def test_rigid_fit_matches_the_batched_fit_and_handles_reflections_and_lines(rng):
    from vitacman.geometry import rigid_fit

    R_true = Rotation.random(random_state=3).as_matrix()
    src = rng.normal(size=(100, 3)) * 0.01
    dst = src @ R_true.T + np.array([1e-3, -2e-3, 5e-4]) + rng.normal(size=(100, 3)) * 1e-5
    single, batched = rigid_fit(src, dst), kabsch(src, dst)
    assert single.valid and np.allclose(single.R, batched.R, atol=1e-10)
    assert np.allclose(single.t, batched.t, atol=1e-12)
    mirrored = rigid_fit(src, src * np.array([1.0, 1.0, -1.0]))
    assert np.isclose(np.linalg.det(mirrored.R), 1.0)
    assert np.allclose(mirrored.R, kabsch(src, src * np.array([1.0, 1.0, -1.0])).R, atol=1e-9)
    line = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0])
    assert not rigid_fit(line, line + 1).valid and not rigid_fit(src[:2], dst[:2]).valid
    with pytest.raises(ValueError, match="rigid_fit"):
        rigid_fit(src, dst[:, :2])
