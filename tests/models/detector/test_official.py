"""detector=official: the authors' released detector, by layout, by loading and by the
specification's formulas (../shared/reference/official_detector_forward.md)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from vitacman.models.detector.official import (
    GlobalCrossAttention,
    MaskedBiasLinear,
    OfficialConfig,
    OfficialDetector,
    OfficialPredictor,
    SinePositionEncoding,
    delta_to_box,
    load_official_detector,
    proposal_anchors,
)

# names and shapes of the released model's state dict, in order (computed from the authors'
# module without weights: ../shared/reference/official_detector_keys.json)
REFERENCE = Path(__file__).parent / "data" / "official_detector_keys.json"
VIT = "detector.backbone.0._backbone.backbone."
# every width and count reduced; the names stay those of the release
SMALL = OfficialConfig(embed_dim=64, depth=4, heads=4, mlp_dim=96, storage_tokens=2, hidden=64,
                       nheads=4, ffn=80, encoder_layers=1, decoder_layers=2, queries=40,
                       proposals=20, rpe_hidden=16, min_box=6.25, image_size=128)


def test_layout_is_the_released_one():
    """746 tensors in the released order and shapes, the decoder's heads tied to the
    detector's (56 aliased names), 421,245,796 values."""
    with torch.device("meta"):
        model = OfficialDetector()
    state = model.state_dict()
    assert [(k, list(v.shape)) for k, v in state.items()] == list(
        json.loads(REFERENCE.read_text()).items())
    assert sum(v.numel() for v in state.values()) == 421_245_796
    detr = model.detector
    assert detr.transformer.decoder.class_embed is detr.class_embed
    assert detr.transformer.decoder.bbox_embed is detr.bbox_embed
    assert sum(k.startswith(VIT) for k in state) == 368


def released_files(tmp_path, seed=0):
    """A random state of SMALL in their two files: the backbone's own keys, and a flat dict
    of the wrapper's `detector.*` keys without the backbone (as `vitl16_detr.pth`)."""
    g = torch.Generator().manual_seed(seed)
    state, drawn = {}, {}  # tied names (the decoder's heads) get the same tensor, as saved
    for name, tensor in OfficialDetector(SMALL).state_dict().items():
        if name.endswith("bias_mask") or name.endswith("periods"):
            state[name] = tensor.clone()
        else:
            key = tensor.data_ptr()
            drawn.setdefault(key, 0.2 * torch.randn(tensor.shape, generator=g))
            state[name] = drawn[key]
    backbone = tmp_path / "dinov3_vit.pth"
    torch.save({k[len(VIT):]: v for k, v in state.items() if k.startswith(VIT)}, backbone)
    detr = tmp_path / "detr.pth"
    torch.save({k: v for k, v in state.items() if not k.startswith(VIT)}, detr)
    return state, backbone, detr


def test_their_two_files_load_by_name_and_the_model_runs(tmp_path):
    state, backbone, detr = released_files(tmp_path)
    model = load_official_detector(detr, backbone, SMALL)
    for name, tensor in model.state_dict().items():
        torch.testing.assert_close(tensor, state[name], rtol=0, atol=0, msg=name)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (90, 150, 3), dtype=np.uint8)
    with torch.no_grad():
        logits, boxes = model(torch.randn(1, 3, 128, 128))
    assert logits.shape == (1, SMALL.proposals, 2) and boxes.shape == (1, SMALL.proposals, 4)
    assert torch.isfinite(logits).all() and (boxes >= 0).all() and (boxes <= 128).all()
    detections = OfficialPredictor(model, score_threshold=0.0).predict(rgb)
    assert detections.image_size == (90, 150) and len(detections.boxes_xyxy)
    assert set(detections.labels.tolist()) <= {1, 2}  # ours: 1 holdable, 2 movable
    b = detections.boxes_xyxy
    assert (b == np.round(b)).all() and (b[:, [0, 2]] <= 149).all() and (b[:, [1, 3]] <= 89).all()
    assert (np.diff(detections.scores) <= 0).all()


def test_a_file_that_does_not_fit_is_refused_naming_the_key(tmp_path):
    state, backbone, detr = released_files(tmp_path)
    head = torch.load(detr, weights_only=True)
    for name, bad, match in [
        ("missing.pth", {k: v for k, v in head.items() if k != "detector.query_embed.weight"},
         "missing 'detector.query_embed.weight'"),
        ("hub.pth", {"model": {k[len("detector."):]: v for k, v in head.items()}},
         "unexpected key 'model'"),
        ("shape.pth", {**head, "detector.query_embed.weight": torch.zeros(7, 64)},
         r"query_embed.weight is \(7, 64\) in the file, \(40, 64\) in the model"),
    ]:
        torch.save(bad, tmp_path / name)
        with pytest.raises(ValueError, match=match):
            load_official_detector(tmp_path / name, backbone, SMALL)
    with pytest.raises(ValueError, match="pass the backbone file too"):
        load_official_detector(detr, None, SMALL)
    torch.save({k: v for k, v in torch.load(backbone, weights_only=True).items()
                if k != "norm.bias"}, tmp_path / "vit.pth")
    with pytest.raises(ValueError, match="missing norm.bias"):
        load_official_detector(detr, tmp_path / "vit.pth", SMALL)


def test_proposal_anchors_and_box_refinement_follow_the_specification():
    anchors, valid, side = proposal_anchors((64, 64), 16, 50.0)
    assert anchors.shape == (16384 + 4096 + 1024 + 256, 4) and side == 1024.0
    assert int((~valid).sum()) == 508 + 252  # the outer rings of the two finest levels
    assert anchors[0].tolist() == [1024.0] * 4  # invalid: set to the image side
    first_valid = anchors[16384 + 64 + 1]  # level 1, cell (1, 1): stride 16, side 100
    assert first_valid.tolist() == [24.0, 24.0, 100.0, 100.0]
    box = torch.tensor([[100.0, 200.0, 50.0, 4.0]])
    moved = delta_to_box(box, torch.tensor([[0.1, -0.5, math.log(2.0), 10.0]]), (1024, 1024))
    gh = 4 * math.exp(abs(math.log(16 / 1000)))  # dh clamped to ln(1000 / 16): 250 px
    torch.testing.assert_close(moved, torch.tensor([[105.0, 198.0, 100.0, gh]]))
    clipped = delta_to_box(torch.tensor([[10.0, 10.0, 40.0, 40.0]]), torch.zeros(1, 4), (1024,) * 2)
    torch.testing.assert_close(clipped, torch.tensor([[15.0, 15.0, 30.0, 30.0]]))  # x1, y1 -> 0


def test_encodings_and_the_masked_key_bias_follow_the_specification():
    with torch.device("meta"):
        periods = OfficialDetector().vit.rope_embed.periods
    assert periods.shape == (16,)
    fresh = OfficialDetector(SMALL).vit.rope_embed.periods  # head dim 16: 4 periods
    torch.testing.assert_close(fresh, 100.0 ** (torch.arange(4.0) / 4))
    pos = SinePositionEncoding(384)(64, 64)
    assert pos.shape == (4096, 768)
    y0 = 0.5 / (64 + 1e-6) * 2 * math.pi
    x1 = 1.5 / (64 + 1e-6) * 2 * math.pi
    t1 = 10000 ** (2 / 384)
    assert pos[1, 0].item() == pytest.approx(math.sin(y0))       # row 0, column 1: y first
    assert pos[1, 3].item() == pytest.approx(math.cos(y0 / t1))
    assert pos[1, 384].item() == pytest.approx(math.sin(x1))     # then x
    qkv = MaskedBiasLinear(8)
    torch.nn.init.normal_(qkv.bias)
    x = torch.randn(3, 8)
    k_part = qkv(x)[:, 8:16]
    torch.testing.assert_close(k_part, x @ qkv.weight[8:16].T)  # no key bias


def test_the_cross_attention_bias_is_the_two_edge_mlps_row_major():
    """bias[h, q, i w + j] = cpb_mlp2(y1 - py_i, y2 - py_i)[h] + cpb_mlp1(x1 - px_j,
    x2 - px_j)[h], checked against a loop over the cells (values all equal: the bias alone
    decides the attention weights)."""
    torch.manual_seed(0)
    attn = GlobalCrossAttention(8, 2, 16, stride=16).double()
    h, w, nq = 3, 4, 2
    boxes = torch.tensor([[[30.0, 20.0, 24.0, 16.0], [10.0, 40.0, 8.0, 30.0]]], dtype=torch.float64)
    query = torch.randn(1, nq, 8, dtype=torch.float64)
    key = torch.zeros(1, h * w, 8, dtype=torch.float64)  # equal logits apart from the bias
    value = torch.randn(1, h * w, 8, dtype=torch.float64)
    with torch.no_grad():
        attn.k.weight.zero_()
        attn.k.bias.zero_()
        out = attn(query, key, value, boxes, (h, w))
        expected = torch.zeros_like(out)
        v = attn.v(value).view(1, h * w, 2, 4)
        for q in range(nq):
            cx, cy, bw, bh = boxes[0, q]
            heads = []
            for head in range(2):
                bias = torch.stack([
                    attn.cpb_mlp2(torch.stack([cy - bh / 2 - (i + 0.5) * 16,
                                               cy + bh / 2 - (i + 0.5) * 16]))[head]
                    + attn.cpb_mlp1(torch.stack([cx - bw / 2 - (j + 0.5) * 16,
                                                 cx + bw / 2 - (j + 0.5) * 16]))[head]
                    for i in range(h) for j in range(w)])
                heads.append(torch.softmax(bias, 0) @ v[0, :, head])
            expected[0, q] = attn.proj(torch.cat(heads))
    torch.testing.assert_close(out, expected)
