"""The fine-level spatial prior, the dense (one-to-many) proposal assignment and the varifocal
(IoU-aware) class loss."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from tests.models.detector.conftest import TINY_NET

from vitacman.models.detector.detr import DETRHead, SpatialPrior, cell_boxes
from vitacman.models.detector.losses import SetCriterion, dense_assignment, varifocal_loss
from vitacman.models.detector.net import build_detector

HEAD = {"d_model": 32, "nhead": 2, "enc_layers": 1, "dec_layers": 2, "ffn_dim": 64,
        "num_queries": 5, "query_selection": True}


def test_cell_boxes_tile_the_image():
    cells = cell_boxes(2, 4, "cpu")
    assert cells.shape == (8, 4)
    np.testing.assert_allclose(cells[5].numpy(), [0.375, 0.75, 0.25, 0.5])
    np.testing.assert_allclose((cells[:, 2] * cells[:, 3]).sum().item(), 1.0)


def test_a_tiny_box_is_learned_by_the_cell_holding_its_centre_only():
    cells = cell_boxes(4, 4, "cpu")                      # cells 0.25 wide
    tiny = torch.tensor([[0.55, 0.30, 0.02, 0.02]])      # centre in row 1, column 2
    assigned = dense_assignment(cells, tiny)
    assert assigned.tolist() == [-1] * 6 + [0] + [-1] * 9


def test_a_large_box_is_learned_by_its_central_tokens_and_overlaps_go_to_the_smaller():
    cells = cell_boxes(8, 8, "cpu")                      # centres at (k + 0.5) / 8
    large = [0.5, 0.5, 1.0, 1.0]                         # central half: |offset| <= 0.25
    small = [0.5625, 0.5625, 0.05, 0.05]                 # inside the large box's centre
    assigned = dense_assignment(cells, torch.tensor([large, small])).reshape(8, 8)
    centre = torch.full((8, 8), -1)
    centre[2:6, 2:6] = 0
    centre[4, 4] = 1
    assert torch.equal(assigned, centre)
    assert dense_assignment(cells, torch.zeros(0, 4)).eq(-1).all()


def test_varifocal_loss_by_hand():
    logits = torch.tensor([[2.0, -1.0], [0.5, 0.0]])
    onehot = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    quality = torch.tensor([[0.6, 0.9], [0.3, 0.0]])     # only onehot entries count
    p = logits.sigmoid()
    expected = (0.6 * F.binary_cross_entropy_with_logits(logits[0, 0], torch.tensor(0.6))
                + sum(0.75 * p[i, j] ** 2 * F.softplus(logits[i, j])
                      for i, j in ((0, 1), (1, 0), (1, 1))))
    got = varifocal_loss(logits, onehot, quality, alpha=0.75, gamma=2.0)
    np.testing.assert_allclose(got.item(), expected.item(), rtol=1e-6)


def test_varifocal_scores_rise_with_the_fit():
    """Two positives scoring 0.5: each is pulled towards its IoU, the good fit up, the poor
    one down."""
    logits = torch.zeros(2, 1, requires_grad=True)
    varifocal_loss(logits, torch.ones(2, 1), torch.tensor([[0.9], [0.3]])).backward()
    assert logits.grad[0, 0] < 0 < logits.grad[1, 0]


def test_spatial_prior_gives_a_fine_grid_and_the_proposals_use_it():
    for blocks in (0, 2):
        prior = SpatialPrior(32, stride=8, width=16, blocks=blocks)
        fine, fh, fw = prior(torch.randn(2, 3, 32, 48), torch.randn(2, 6, 32), 2, 3)
        assert fine.shape == (2, 24, 32) and (fh, fw) == (4, 6)
    torch.manual_seed(0)
    net = DETRHead(16, 2, spatial_prior=True, prior_width=16, prior_stride=8, **HEAD)
    out = net(torch.randn(2, 2, 3, 16), torch.randn(2, 3, 32, 48))
    assert out["enc_logits"].shape == (2, 24, 2) and out["enc_cells"].shape == (24, 4)
    assert out["logits"].shape == (2, 2, 5, 2)
    with pytest.raises(ValueError, match="needs the images"):
        net(torch.randn(2, 2, 3, 16))
    with pytest.raises(ValueError, match="not a multiple of its stride"):
        net(torch.randn(2, 2, 3, 16), torch.randn(2, 3, 36, 48))
    for stride in (14, 2, 0):
        with pytest.raises(ValueError, match="power-of-two"):
            SpatialPrior(32, stride=stride)


def test_a_backbone_on_a_downsampled_image_keeps_the_prior_at_full_resolution():
    """backbone_image_size half of image_size: the ViT's token grid halves, the fine level
    keeps its stride in input pixels (4x the tokens per side: 8 px cells of 32 px tokens)."""
    net_cfg = {**TINY_NET, "image_size": [256, 192], "backbone_image_size": [128, 96],
               "head": {**TINY_NET["head"], "query_selection": True, "spatial_prior": True,
                        "prior_width": 16, "prior_stride": 8}}
    net = build_detector(net_cfg)
    seen = []
    net.backbone.register_forward_pre_hook(lambda _, args: seen.append(args[0].shape))
    images = torch.rand(2, 3, 192, 256, requires_grad=True)
    out = net(images)
    assert seen == [(2, 3, 96, 128)]                     # the ViT got the downsampled copy
    assert out["enc_logits"].shape == (2, 24 * 32, 2)
    np.testing.assert_allclose(out["enc_cells"][0, 2:].numpy(), [1 / 32, 1 / 24], rtol=1e-6)
    tokens = net.backbone(torch.rand(1, 3, 96, 128))
    assert tokens.shape[1:3] == (6, 8)
    out["enc_logits"].sum().backward()
    assert images.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="the network takes 256x192"):
        net(torch.rand(1, 3, 96, 128))
    default = build_detector({**net_cfg, "head": {**net_cfg["head"], "prior_stride": None}})
    assert default.head.spatial_prior.stride == 16       # half a 32-pixel token
    with pytest.raises(ValueError, match="one integer multiple"):
        build_detector({**net_cfg, "backbone_image_size": [128, 64]})
    with pytest.raises(ValueError, match="backbone_image_size 120x96 is not a multiple"):
        build_detector({**net_cfg, "backbone_image_size": [120, 96]})


def test_dense_proposal_loss_has_many_positives_and_trains_the_proposal_heads():
    torch.manual_seed(0)
    net = DETRHead(16, 2, **HEAD)
    out = net(torch.randn(1, 4, 4, 16))
    target = {"labels": torch.tensor([1]), "boxes": torch.tensor([[0.5, 0.5, 1.0, 1.0]])}
    criterion = SetCriterion(proposal_assignment="dense", class_loss="varifocal")
    terms = criterion(out, [target])
    # the central 2x2 tokens learn the box: the L1 term is their mean distance to it
    central = out["enc_boxes"][0].detach().reshape(4, 4, 4)[1:3, 1:3].reshape(4, 4)
    expected_l1 = (central - target["boxes"]).abs().sum().item() / 4
    hungarian = SetCriterion(class_loss="varifocal")(out, [target])
    assert terms["proposal"].item() != pytest.approx(hungarian["proposal"].item())
    enc = SetCriterion(proposal_assignment="dense").dense_terms(
        out["enc_logits"], out["enc_boxes"], out["enc_cells"], [target])
    np.testing.assert_allclose(enc["bbox"].item(), expected_l1, rtol=1e-5)
    terms["proposal"].backward()
    assert net.enc_class_head.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="proposal_assignment"):
        SetCriterion(proposal_assignment="nearest")
    with pytest.raises(ValueError, match="class_loss"):
        SetCriterion(class_loss="softmax")


def test_per_class_selection_takes_the_best_tokens_of_each_class():
    torch.manual_seed(0)
    net = DETRHead(16, 2, select_per_class=True, **{**HEAD, "num_queries": 4})
    with torch.no_grad():
        net.enc_class_head.weight.normal_(0, 1.0)
    out = net(torch.randn(2, 3, 4, 16))
    logits = out["enc_logits"].detach()
    for b in range(2):
        for c in range(2):
            best = set(logits[b, :, c].topk(2).indices.tolist())
            assert set(out["enc_topk"][b, 2 * c:2 * c + 2].tolist()) == best
    with pytest.raises(ValueError, match="divisible"):
        DETRHead(16, 2, select_per_class=True, **{**HEAD, "num_queries": 5})
