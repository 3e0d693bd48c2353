"""PointNet++ ops against brute-force references on random clouds."""

import numpy as np
import pytest
import torch

from vitacman.models.pointnet2 import (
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
    for b in range(3):
        for s in range(30):
            c = centroids[b, s].numpy()
            inside = [j for j, p in enumerate(clouds[b].numpy())
                      if np.sum((p - c) ** 2) <= radius ** 2][:nsample]
            want = inside + [inside[0]] * (nsample - len(inside))
            assert idx[b, s].tolist() == want


def test_ball_query_pads_when_the_cloud_is_small():
    xyz = torch.rand(1, 5, 3, dtype=torch.float64)
    idx = ball_query(xyz, xyz[:, :2], 10.0, 8)
    assert idx[0, 0].tolist() == [0, 1, 2, 3, 4, 0, 0, 0]


def test_three_interpolate_matches_brute_force(clouds):
    known, query = clouds[:, :40], clouds[:, 40:]
    feats = torch.randn(3, 5, 40, dtype=torch.float64)
    out = three_interpolate(query, known, feats)
    assert out.shape == (3, 5, 160)
    for b in range(3):
        for i in range(0, 160, 7):
            d = np.linalg.norm(known[b].numpy() - query[b, i].numpy(), axis=1)
            nn = np.argsort(d)[:3]
            w = 1 / (d[nn] + 1e-8)
            want = (feats[b][:, nn].numpy() * (w / w.sum())).sum(1)
            np.testing.assert_allclose(out[b, :, i], want, rtol=1e-9)


def test_three_interpolate_with_one_or_two_known_points(clouds):
    feats = torch.randn(3, 4, 1, dtype=torch.float64)
    out = three_interpolate(clouds, clouds[:, :1], feats)
    np.testing.assert_allclose(out, feats.expand(-1, -1, 200))
    two = three_interpolate(clouds, clouds[:, :2], torch.ones(3, 4, 2, dtype=torch.float64))
    np.testing.assert_allclose(two, 1.0)


def test_distances_stay_float32_under_autocast():
    a = torch.rand(1, 10, 3) + 1.0
    with torch.autocast("cpu", dtype=torch.bfloat16):
        d = square_distance(a, a)
    assert d.dtype == torch.float32
    np.testing.assert_allclose(d, torch.cdist(a, a) ** 2, atol=1e-5)
