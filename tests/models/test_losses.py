"""The paper's loss on a hand-computed example, zero-flow points, and FlowBot3D's loss."""

import math

import torch

from vitacman.models.losses import (
    end_point_error,
    flowbot3d_loss,
    normalize_flow,
    vitacman_flow_loss,
)


def test_vitacman_loss_hand_computed():
    # point 0: q = (1, 0, 0) * 0.01, q^ = (0.5, 0.5, 0) * 0.01 -> rel L1 = 1.0 / 1 = 1.0,
    #          cos = 0.5 / (sqrt(0.5) * 1) = 1/sqrt(2)
    # point 1: q = (0, 0.02, 0), q^ = (0, 0.02, 0) -> 0, cos = 1
    # point 2: q = 0 (off the part), q^ = (0.0005, 0, 0) -> 0.0005 / eps(1e-3) = 0.5, no cosine
    pred = torch.tensor([[[0.005, 0.005, 0], [0, 0.02, 0], [0.0005, 0, 0]]])
    target = torch.tensor([[[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0]]])
    out = vitacman_flow_loss(pred, target, eps=1e-3)
    magnitude = (1.0 + 0.0 + 0.5) / 3
    direction = ((1 - 1 / math.sqrt(2)) + 0.0 + 0.0) / 3
    assert math.isclose(out["magnitude"].item(), magnitude, rel_tol=1e-5)
    assert math.isclose(out["direction"].item(), direction, rel_tol=1e-5)
    assert math.isclose(out["loss"].item(), magnitude + direction, rel_tol=1e-5)


def test_vitacman_loss_finite_with_zero_flow_and_zero_prediction():
    zero = torch.zeros(2, 50, 3, requires_grad=True)
    out = vitacman_flow_loss(zero, torch.zeros(2, 50, 3))
    assert out["loss"].item() == 0.0
    out["loss"].backward()
    assert torch.isfinite(zero.grad).all()
    # zero prediction of a non-zero flow: magnitude 1 and direction 1 on every point
    target = torch.randn(2, 50, 3) * 0.01 + 0.02
    pred = torch.zeros(2, 50, 3, requires_grad=True)
    out = vitacman_flow_loss(pred, target)
    assert math.isclose(out["magnitude"].item(), 1.0, rel_tol=1e-6)
    assert math.isclose(out["direction"].item(), 1.0, rel_tol=1e-6)
    out["loss"].backward()
    assert torch.isfinite(pred.grad).all()


def test_perfect_prediction_is_zero_loss():
    target = torch.randn(3, 40, 3) * 0.01
    target[:, :10] = 0
    out = vitacman_flow_loss(target.clone(), target)
    assert out["loss"].item() < 1e-6


def test_flowbot3d_normalisation_and_loss():
    flow = torch.zeros(1, 4, 3)
    flow[0, 1] = torch.tensor([0.0, 0.03, 0.04])  # norm 0.05, the largest
    flow[0, 2] = torch.tensor([0.01, 0.0, 0.0])
    target = normalize_flow(flow)
    torch.testing.assert_close(target[0, 1], torch.tensor([0.0, 0.6, 0.8]))
    torch.testing.assert_close(target[0, 2], torch.tensor([0.2, 0.0, 0.0]))
    assert torch.isfinite(normalize_flow(torch.zeros(1, 4, 3))).all()
    pred = target.clone()
    pred[0, 0] = torch.tensor([1.0, 0.0, 0.0])  # squared error 1 on one of 4 points
    assert math.isclose(flowbot3d_loss(pred, target)["loss"].item(), 0.25, rel_tol=1e-6)


def test_end_point_error_on_the_mask():
    pred, target = torch.zeros(1, 3, 3), torch.tensor([[[3.0, 4, 0], [0, 0, 1], [9, 9, 9]]])
    mask = torch.tensor([[1.0, 1.0, 0.0]])
    assert math.isclose(end_point_error(pred, target, mask).item(), 3.0)


def test_direction_gradient_at_a_zero_prediction_is_bounded_and_points_at_the_target():
    target = torch.tensor([[[0.0, 0.01, 0.0], [0.02, 0.0, 0.0]]])
    pred = torch.zeros_like(target, requires_grad=True)
    vitacman_flow_loss(pred, target, eps=1e-3)["direction"].backward()
    g = -pred.grad[0]  # descent direction
    assert torch.isfinite(g).all() and g.norm(dim=-1).max() < 1e4
    cos = torch.nn.functional.cosine_similarity(g, target[0], dim=-1)
    torch.testing.assert_close(cos, torch.ones(2))


def test_cosine_is_exact_for_predictions_longer_than_eps():
    target = torch.tensor([[[0.0, 0.01, 0.0]]])
    pred = torch.tensor([[[0.01, 0.01, 0.0]]])  # 45 degrees, |pred| > eps
    out = vitacman_flow_loss(pred, target, eps=1e-3)
    assert math.isclose(out["direction"].item(), 1 - 1 / math.sqrt(2), rel_tol=1e-5)
