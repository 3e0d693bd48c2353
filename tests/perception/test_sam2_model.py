"""SAM2: the released checkpoint's layout, its file loaded by name, and the mask stage run
through the real image model (a small trunk, random weights) with box prompts."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from vitacman.perception.detections import Detections
from vitacman.perception.masks import Sam2Masker, make_masker
from vitacman.perception.sam2_model import (
    VIDEO_ONLY,
    HieraLayout,
    Sam2BoxPredictor,
    build_model,
    hf_name,
    load_released,
    released_to_hf,
)

pytest.importorskip("transformers", reason="the `vision` extra (make setup installs it)")

# names and shapes of sam2.1_hiera_large.pt's `model` dict (the facebookresearch/sam2
# repository's SAM2Base built from configs/sam2.1/sam2.1_hiera_l.yaml, listed from its module
# tree without weights)
REFERENCE = Path(__file__).parent / "data" / "sam2.1_hiera_l_keys.json"
TRUNK = re.compile(r"^image_encoder\.trunk\.blocks\.(\d+)\.(.*)$")
# a trunk of five blocks at width 16 (global attention in the third stage, never at a stage's
# first block, as in the releases); everything else keeps the release's sizes
SMALL = HieraLayout(embed_dim=16, heads=1, stages=(1, 1, 2, 1), global_blocks=(3,),
                    windows=(8, 4, 14, 7))


def reference():
    return json.loads(REFERENCE.read_text())


def expected_of(model):
    return {k: v.shape for k, v in model.state_dict().items()}


def test_layout_is_the_released_one():
    """903 tensors (224,446,898 values); all but the video memory's 160 land on the 741 of the
    transformers image model (four point embeddings in one table, the positional encoding in
    two places), each of its own shape, none left empty."""
    ref = reference()
    assert len(ref) == 903 and sum(int(np.prod(s)) for s in ref.values()) == 224_446_898
    video = [k for k in ref if k.startswith(VIDEO_ONLY)]
    assert len(video) == 160  # memory attention 106, memory encoder 40, pointers and encodings 14
    with torch.device("meta"):
        model = build_model(HieraLayout.of("large"))
    expected = expected_of(model)
    assert len(expected) == 741
    state = {k: torch.empty(s, device="meta") for k, s in ref.items()}
    out = released_to_hf(state, expected)
    assert sorted(out) == sorted(expected)
    # the blocks that change width (the first of stages 2-4) carry the projection
    assert [int(m.group(1)) for k in ref if (m := TRUNK.match(k)) and m.group(2) ==
            "proj.weight"] == [2, 8, 44]


def released_state(layout, seed=0):
    """A random state dict of the release's names for a model of `layout` (the trunk's blocks
    renamed from the reference's block 0 and block 2, the first with a projection), and the
    transformers model's state it must load as."""
    ref = reference()
    expected = expected_of(build_model(layout))
    plain = {m.group(2) for k in ref if (m := TRUNK.match(k)) and m.group(1) == "0"}
    first = {m.group(2) for k in ref if (m := TRUNK.match(k)) and m.group(1) == "2"}
    starts = np.cumsum((0, *layout.stages[:-1]))[1:]
    names = [k for k in ref if not TRUNK.match(k)]
    for i in range(sum(layout.stages)):
        names += [f"image_encoder.trunk.blocks.{i}.{n}"
                  for n in sorted(first if i in starts else plain)]
    g = torch.Generator().manual_seed(seed)
    state = {}
    for name in names:
        point = re.match(r"^sam_prompt_encoder\.point_embeddings\.\d\.weight$", name)
        if name.startswith(VIDEO_ONLY) or point or name.endswith("gaussian_matrix"):
            shape = ref[name]
        else:
            shape = expected[hf_name(name)]
        state[name] = 0.1 * torch.randn(tuple(shape), generator=g)
    return state, expected


def test_released_file_loads_by_name_and_every_misfit_is_named(tmp_path):
    state, expected = released_state(SMALL)
    path = tmp_path / "sam2_small.pt"
    torch.save({"model": state}, path)
    model = load_released(path, SMALL)
    loaded = model.state_dict()
    for name, tensor in state.items():
        if name.startswith(VIDEO_ONLY) or "point_embeddings" in name:
            continue
        target = ("prompt_encoder.shared_embedding.positional_embedding"
                  if name.endswith("gaussian_matrix") else hf_name(name))
        torch.testing.assert_close(loaded[target], tensor, rtol=0, atol=0, msg=name)
    torch.testing.assert_close(loaded["shared_image_embedding.positional_embedding"],
                               state["sam_prompt_encoder.pe_layer.positional_encoding_gaussian_"
                                     "matrix"], rtol=0, atol=0)
    points = torch.cat([state[f"sam_prompt_encoder.point_embeddings.{i}.weight"]
                        for i in range(4)])
    torch.testing.assert_close(loaded["prompt_encoder.point_embed.weight"], points)
    with pytest.raises(ValueError, match=r"1 unexpected \(e.g. \['image_encoder.trunk.extra'"):
        released_to_hf({**state, "image_encoder.trunk.extra": torch.zeros(1)}, expected)
    short = {k: v for k, v in state.items() if k != "sam_mask_decoder.conv_s0.weight"}
    with pytest.raises(ValueError, match=r"1 missing \(e.g. \['mask_decoder.conv_s0.weight'"):
        released_to_hf(short, expected)
    with pytest.raises(ValueError, match=r"of another shape \(e.g. \['vision_encoder.backbone"):
        load_released(path, HieraLayout(**{**SMALL.__dict__, "embed_dim": 24}))
    with pytest.raises(ValueError, match="SAM2 size 'huge' is not known"):
        HieraLayout.of("huge")


def test_mask_stage_runs_the_image_model_on_box_prompts(tmp_path):
    """Boxes in, one mask a box at the image's size, through make_masker's loading code."""
    state, _ = released_state(SMALL, seed=1)
    path = tmp_path / "sam2.1_small.pt"
    torch.save({"model": state}, path)
    h, w = 96, 128
    yy, xx = np.mgrid[0:h, 0:w]
    rgb = np.full((h, w, 3), 40, np.uint8)
    rgb[20:70, 30:90] = (200, 180, 160)  # a door
    depth = np.full((h, w), 1.0, np.float32)
    boxes = np.array([[30, 20, 90, 70], [50, 40, 60, 50]], np.float32)
    detections = Detections(boxes, np.array([2, 1]), np.array([0.9, 0.8]), (h, w))
    masker = Sam2Masker(path, SMALL, max_hole_area=None)
    out = masker(rgb, depth, detections)
    assert out.masks.shape == (2, h, w) and out.masks.dtype == bool
    predictor = masker.predictor
    raw = predictor(rgb, boxes)
    assert raw.shape == (2, h, w) and raw.dtype == bool
    assert (out.masks >= raw).all()  # holes filled, nothing taken away
    assert predictor(rgb, np.zeros((0, 4))).shape == (0, h, w)
    x = predictor.tensor(rgb)
    assert x.shape == (1, 3, 1024, 1024) and x.dtype == torch.float32
    with pytest.raises(ValueError, match=r"\(H, W, 3\) RGB image"):
        predictor(rgb[..., 0], boxes)
    # the box prompt matters: another box, another mask logit map
    model = predictor.model
    a = model(pixel_values=x, input_boxes=torch.tensor([[[0.0, 0, 512, 512]]]),
              multimask_output=False).pred_masks
    b = model(pixel_values=x, input_boxes=torch.tensor([[[512.0, 512, 1000, 1000]]]),
              multimask_output=False).pred_masks
    assert a.shape == b.shape == (1, 1, 1, 256, 256) and not torch.allclose(a, b)
    with pytest.raises(ValueError, match="not a SAM2 state dict of this size"):
        make_masker({"name": "sam2", "sam2": {"checkpoint": str(path), "size": "tiny"}})


def test_box_predictor_scales_boxes_to_the_square_frame():
    """A box over the whole image is the whole 1024 frame, whatever the aspect."""
    seen = {}

    class Probe(torch.nn.Module):
        def forward(self, pixel_values, input_boxes, multimask_output):
            seen["boxes"], seen["shape"] = input_boxes, pixel_values.shape

            class Out:
                pred_masks = torch.ones(1, input_boxes.shape[1], 1, 256, 256)
            return Out()

    masks = Sam2BoxPredictor(Probe())(np.zeros((60, 200, 3), np.uint8),
                                      np.array([[0, 0, 200, 60], [100, 30, 150, 45]]))
    torch.testing.assert_close(seen["boxes"], torch.tensor([[[0.0, 0, 1024, 1024],
                                                              [512, 512, 768, 768]]]))
    assert seen["shape"] == (1, 3, 1024, 1024) and masks.shape == (2, 60, 200) and masks.all()
