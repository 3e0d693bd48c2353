"""Two-stage query selection: encoder proposals on the patch-cell anchors, the top-k of them as
the decoder's (detached, image-dependent) references, and their own Hungarian-matched loss."""

import itertools

import numpy as np
import pytest
import torch

from vitacman.models.detector.box_ops import cxcywh_to_xyxy, generalized_box_iou
from vitacman.models.detector.detr import DETRHead, cell_anchors
from vitacman.models.detector.losses import SetCriterion, sigmoid_focal_loss

HEAD = {"d_model": 32, "nhead": 2, "enc_layers": 1, "dec_layers": 2, "ffn_dim": 64}


def head(num_queries: int = 5, **kwargs) -> DETRHead:
    torch.manual_seed(0)
    return DETRHead(16, 2, num_queries=num_queries, **HEAD, **kwargs)


def test_cell_anchors_are_the_patch_centres():
    anchors = cell_anchors(2, 3, 0.1, "cpu")
    expected = [[x, y, 0.1, 0.1] for y in (0.25, 0.75) for x in (1 / 6, 0.5, 5 / 6)]
    np.testing.assert_allclose(anchors.numpy(), expected, atol=1e-7)


def test_shapes_and_proposals_start_on_the_anchors():
    net = head(num_queries=5, query_selection=True, proposal_size=0.15)
    out = net(torch.randn(3, 4, 6, 16))
    assert out["logits"].shape == (2, 3, 5, 2) and out["boxes"].shape == (2, 3, 5, 4)
    assert out["enc_logits"].shape == (3, 24, 2) and out["enc_boxes"].shape == (3, 24, 4)
    assert out["enc_topk"].shape == (3, 5) and out["references"].shape == (3, 5, 4)
    # the box heads start at zero offset: proposals are the anchors, layer 0 boxes the references
    anchors = cell_anchors(4, 6, 0.15, "cpu").expand(3, -1, -1)
    torch.testing.assert_close(out["enc_boxes"], anchors, atol=1e-5, rtol=0)
    torch.testing.assert_close(out["boxes"][0], out["references"], atol=1e-5, rtol=0)


def test_references_are_the_top_k_proposals_detached():
    net = head(num_queries=5, query_selection=True)
    with torch.no_grad():                    # proposals away from the anchors, distinct scores
        net.enc_box_head.layers[-1].weight.normal_(0, 0.5)
        net.enc_class_head.weight.normal_(0, 1.0)
    out = net(torch.randn(2, 3, 4, 16))
    scores = out["enc_logits"].detach().max(-1).values.numpy()
    for b in range(2):
        best = np.argsort(-scores[b], kind="stable")[:5]
        np.testing.assert_array_equal(out["enc_topk"][b].numpy(), best)
        torch.testing.assert_close(out["references"][b], out["enc_boxes"][b, best].detach())
    assert not out["references"].requires_grad and out["enc_boxes"].requires_grad


def test_references_depend_on_the_image_only_with_query_selection():
    images = torch.randn(2, 3, 4, 16)
    selected = head(query_selection=True)(images)["references"]
    learned = head(query_selection=False)(images)["references"]
    assert (selected[0] - selected[1]).abs().max() > 1e-3
    torch.testing.assert_close(learned[0], learned[1], atol=0, rtol=0)


def brute_force_proposal_loss(logits, boxes, labels, target_boxes, criterion):
    """Weighted class + bbox + giou of the minimum-cost assignment over every injective map of
    targets to proposals (one image)."""
    cost = criterion.matcher.cost_matrix(logits, boxes, labels, target_boxes)
    n, t = cost.shape
    perm = min(itertools.permutations(range(n), t),
               key=lambda p: float(sum(cost[q, j] for j, q in enumerate(p))))
    query = torch.tensor(perm)
    onehot = torch.zeros_like(logits)
    onehot[query, labels] = 1.0
    focal = sigmoid_focal_loss(logits, onehot)
    l1 = (boxes[query] - target_boxes).abs().sum()
    giou = torch.stack([generalized_box_iou(cxcywh_to_xyxy(boxes[q][None]),
                                            cxcywh_to_xyxy(target_boxes[j][None]))[0, 0]
                        for j, q in enumerate(perm)])
    return (2.0 * focal + 5.0 * l1 + 2.0 * (1 - giou).sum()) / t


def test_the_proposal_loss_is_matched_and_added():
    net = head(num_queries=3, query_selection=True)
    out = net(torch.randn(1, 2, 3, 16))
    target = {"labels": torch.tensor([1, 0]),
              "boxes": torch.tensor([[0.3, 0.4, 0.2, 0.3], [0.7, 0.6, 0.1, 0.2]])}
    criterion = SetCriterion(weight_proposals=0.5)
    terms = criterion(out, [target])
    expected = brute_force_proposal_loss(out["enc_logits"][0].detach(),
                                         out["enc_boxes"][0].detach(), target["labels"],
                                         target["boxes"], criterion)
    np.testing.assert_allclose(terms["proposal"].item(), expected.item(), rtol=1e-5)
    decoder_only = criterion({k: out[k] for k in ("logits", "boxes")}, [target])
    assert "proposal" not in decoder_only
    np.testing.assert_allclose(terms["loss"].item(),
                               decoder_only["loss"].item() + 0.5 * expected.item(), rtol=1e-5)
    # the encoder proposal heads learn from the proposal loss alone (references are detached)
    decoder_only["loss"].backward(retain_graph=True)
    enc_params = [*net.enc_output.parameters(), *net.enc_class_head.parameters(),
                  *net.enc_box_head.layers[-1].parameters()]   # earlier box layers: 0 at init
    assert all(p.grad is None or not p.grad.any() for p in enc_params)
    terms["proposal"].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in enc_params)


def test_too_few_tokens_for_the_queries_is_refused():
    with pytest.raises(ValueError, match="num_queries=30"):
        head(num_queries=30, query_selection=True)(torch.randn(1, 2, 3, 16))
