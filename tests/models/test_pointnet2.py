"""PointNet++ ops against brute-force references on random clouds."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from vitacman.models.pointnet2 import (
    FeaturePropagation,
    SetAbstractionMSG,
    ball_query,
    farthest_point_sample,
    gather_points,
    square_distance,
    three_interpolate,
)


@pytest.fixture
def clouds():
    g = torch.Generator().manual_seed(0)
    return torch.rand(3, 200, 3, generator=g, dtype=torch.float64)


def naive_fps(xyz: np.ndarray, npoint: int) -> list[int]:
    chosen = [0]
    for _ in range(1, npoint):
        d = np.array([min(np.sum((p - xyz[c]) ** 2) for c in chosen) for p in xyz])
        chosen.append(int(d.argmax()))
    return chosen


def brute_ball_query(xyz: np.ndarray, centroids: np.ndarray, radius: float,
                     nsample: int) -> np.ndarray:
    """One centroid at a time: the indices inside the ball in order, padded with the first."""
    out = np.empty((*centroids.shape[:2], nsample), np.int64)
    for b in range(len(xyz)):
        for s, c in enumerate(centroids[b]):
            inside = list(np.flatnonzero(((xyz[b] - c) ** 2).sum(1) <= radius ** 2)[:nsample])
            out[b, s] = inside + [inside[0]] * (nsample - len(inside))
    return out


def test_square_distance_matches_cdist(clouds):
    d = square_distance(clouds[:, :50], clouds)
    np.testing.assert_allclose(d, torch.cdist(clouds[:, :50], clouds) ** 2, atol=1e-12)


def test_fps_matches_a_naive_loop(clouds):
    idx = farthest_point_sample(clouds, 20)
    for b in range(len(clouds)):
        assert idx[b].tolist() == naive_fps(clouds[b].numpy(), 20)


def test_fps_rejects_bad_npoint(clouds):
    with pytest.raises(ValueError, match="npoint"):
        farthest_point_sample(clouds, 201)


@pytest.mark.parametrize("radius,nsample", [(0.1, 8), (0.3, 16), (2.0, 32), (0.01, 4)])
def test_ball_query_matches_brute_force(clouds, radius, nsample):
    centroid_idx = farthest_point_sample(clouds, 30)
    centroids = gather_points(clouds, centroid_idx)
    idx = ball_query(clouds, centroids, radius, nsample)
    assert idx.shape == (3, 30, nsample)
    np.testing.assert_array_equal(idx, brute_ball_query(clouds.numpy(), centroids.numpy(),
                                                        radius, nsample))


def reference_mlp(mlp, x: torch.Tensor) -> torch.Tensor:
    """The original channels-first layers: 1x1 convolution, batch norm (training statistics
    over every axis but channels), ReLU, with the module's parameters."""
    for conv, norm, _ in zip(mlp[0::3], mlp[1::3], mlp[2::3], strict=True):
        x = F.conv2d(x, conv.weight) if x.dim() == 4 else F.conv1d(x, conv.weight)
        x = F.relu(F.batch_norm(x, None, None, norm.weight, norm.bias, training=True,
                                eps=norm.eps))
    return x


def test_set_abstraction_matches_grouping_then_convolution(clouds):
    """Projection before grouping + channels-last matrix products == the textbook order
    (group [p - c; f], then Conv2d/BatchNorm2d/ReLU on (B, C, S, K), max over K); values and
    gradients, in float64."""
    torch.manual_seed(0)
    sa = SetAbstractionMSG(4, [0.15, 0.3], [8, 16], 5, [[8, 12], [6]]).double().train()
    feats = torch.randn(3, 200, 5, dtype=torch.float64, requires_grad=True)
    centroids, out = sa(clouds, feats)
    assert out.shape == (3, 50, 18)
    torch.testing.assert_close(centroids, gather_points(clouds, farthest_point_sample(clouds, 50)))
    want = []
    for radius, nsample, mlp in zip(sa.radii, sa.nsamples, sa.mlps, strict=True):
        idx = torch.from_numpy(brute_ball_query(clouds.numpy(), centroids.numpy(), radius,
                                                nsample))
        grouped = torch.cat([gather_points(clouds, idx) - centroids[:, :, None],
                             gather_points(feats, idx)], dim=-1)  # (B, S, K, 3 + C)
        want.append(reference_mlp(mlp, grouped.permute(0, 3, 1, 2)).amax(-1).transpose(1, 2))
    want = torch.cat(want, dim=-1)
    torch.testing.assert_close(out, want, rtol=1e-10, atol=1e-12)
    weights = torch.randn_like(out)
    grads = torch.autograd.grad((out * weights).sum(), [feats, *sa.parameters()])
    want_grads = torch.autograd.grad((want * weights).sum(), [feats, *sa.parameters()])
    for g, w in zip(grads, want_grads, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-9, atol=1e-12)


def test_feature_propagation_matches_interpolation_then_convolution(clouds):
    """Against exact distances and the same convolutions. The known points are a cloud of their
    own: at a query point that coincides with a known one, d is the square root of a rounding
    error (~1e-8, the size of the weights' eps), so its 1/d weight is defined only to ~1e-6,
    and BatchNorm in train mode spreads that to every row. The tolerance is the float64
    rounding of the squared-distance expansion |a|^2 + |b|^2 - 2ab (a few eps times |p|^2 <= 3)
    relative to the smallest squared distance."""
    g = torch.Generator().manual_seed(1)
    known_xyz = torch.rand(3, 40, 3, generator=g, dtype=torch.float64)
    known = torch.randn(3, 40, 4, generator=g, dtype=torch.float64)
    skip = torch.randn(3, 200, 3, generator=g, dtype=torch.float64)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        fp = FeaturePropagation([4 + 3, 8, 6]).double().train()
    out = fp(clouds, known_xyz, skip, known)
    interpolated = torch.empty(3, 200, 4, dtype=torch.float64)
    d2_min = np.inf
    for b in range(3):
        d = torch.cdist(clouds[b], known_xyz[b], compute_mode="donot_use_mm_for_euclid_dist")
        d2_min = min(d2_min, float(d.min()) ** 2)
        dist, nn = d.topk(3, largest=False)
        w = 1 / (dist + 1e-8)
        interpolated[b] = ((w / w.sum(1, keepdim=True))[..., None] * known[b][nn]).sum(1)
    want = reference_mlp(fp.mlp, torch.cat([interpolated, skip], -1).transpose(1, 2))
    rtol = 16 * 3 * torch.finfo(torch.float64).eps / d2_min
    assert rtol < 1e-8  # still a float64 check
    torch.testing.assert_close(out, want.transpose(1, 2), rtol=rtol, atol=1e-12)


def test_ball_query_pads_when_the_cloud_is_small():
    xyz = torch.rand(1, 5, 3, dtype=torch.float64)
    idx = ball_query(xyz, xyz[:, :2], 10.0, 8)
    assert idx[0, 0].tolist() == [0, 1, 2, 3, 4, 0, 0, 0]


def test_three_interpolate_matches_brute_force(clouds):
    known, query = clouds[:, :40], clouds[:, 40:]
    feats = torch.randn(3, 40, 5, dtype=torch.float64)
    out = three_interpolate(query, known, feats)
    assert out.shape == (3, 160, 5)
    for b in range(3):
        for i in range(0, 160, 7):
            d = np.linalg.norm(known[b].numpy() - query[b, i].numpy(), axis=1)
            nn = np.argsort(d)[:3]
            w = 1 / (d[nn] + 1e-8)
            want = (feats[b][nn].numpy() * (w / w.sum())[:, None]).sum(0)
            np.testing.assert_allclose(out[b, i], want, rtol=1e-9)


def test_three_interpolate_with_one_or_two_known_points(clouds):
    feats = torch.randn(3, 1, 4, dtype=torch.float64)
    out = three_interpolate(clouds, clouds[:, :1], feats)
    np.testing.assert_allclose(out, feats.expand(-1, 200, -1))
    two = three_interpolate(clouds, clouds[:, :2], torch.ones(3, 2, 4, dtype=torch.float64))
    np.testing.assert_allclose(two, 1.0)


def test_distances_stay_float32_under_autocast():
    a = torch.rand(1, 10, 3) + 1.0
    with torch.autocast("cpu", dtype=torch.bfloat16):
        d = square_distance(a, a)
    assert d.dtype == torch.float32
    np.testing.assert_allclose(d, torch.cdist(a, a) ** 2, atol=1e-5)


def test_grouping_keeps_centimetres_under_bf16_autocast():
    """The first layer acts on absolute coordinates (W p - W c): it runs in float32 also under
    autocast (in bf16 a cloud 3 m from the origin loses 1-2% of its 5 cm neighbourhoods'
    signal); with that one layer, batch norm and ReLU the result is float32's."""
    torch.manual_seed(0)
    sa = SetAbstractionMSG(4, [0.05], [16], 4, [[16]]).train()
    xyz = torch.rand(2, 512, 3) * 0.3 + torch.tensor([3.0, -3.0, 3.0])
    feats = torch.randn(2, 512, 4)
    reference = sa(xyz, feats)[1]
    with torch.autocast("cpu", dtype=torch.bfloat16):
        low = sa(xyz, feats)[1]
    assert (low.float() - reference).abs().max() < 1e-3 * reference.abs().max()
