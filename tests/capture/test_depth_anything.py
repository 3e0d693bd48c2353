"""Depth Anything V2: the released layout, its file loaded by name, and the refiner run through
the real architecture (small random weights) on a capture."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vitacman.capture import DepthAnythingV2Refiner, make_refiner
from vitacman.capture.depth_anything import (
    DepthAnythingV2,
    Layout,
    build_model,
    input_size_of,
    key_pairs,
    released_to_hf,
)

pytest.importorskip("transformers", reason="the `vision` extra (make setup installs it)")

# names and shapes of depth_anything_v2_vitl.pth, in order (the Depth-Anything-V2 repository's
# DepthAnythingV2(encoder="vitl", features=256, out_channels=[256, 512, 1024, 1024]), listed
# from its module tree without weights)
REFERENCE = Path(__file__).parent / "data" / "depth_anything_v2_vitl_keys.json"
RELEASE = Layout.of("vitl", 256, [256, 512, 1024, 1024])
# every width and count reduced (a 5x5 positional grid); the names stay those of the release
SMALL = Layout(embed_dim=32, depth=4, heads=2, taps=(0, 1, 2, 3), features=16,
               out_channels=(8, 16, 32, 32), image_size=70)


def released_state(model, layout):
    """A transformers model's weights under the released names (qkv fused again)."""
    state = model.state_dict()
    return {src: torch.cat([state[d] for d in dst]) if isinstance(dst, tuple) else state[dst]
            for src, dst in key_pairs(layout)}


def test_layout_is_the_released_one():
    """407 tensors of the release's names and shapes (335,315,649 values), each mapped onto one
    tensor of the transformers model (a qkv onto three) with nothing of it left over."""
    reference = json.loads(REFERENCE.read_text())
    assert len(reference) == 407
    assert sum(int(np.prod(s)) for s in reference.values()) == 335_315_649
    with torch.device("meta"):
        state = build_model(RELEASE).state_dict()
    pairs = dict(key_pairs(RELEASE))
    assert sorted(pairs) == sorted(reference)
    covered = []
    for src, dst in pairs.items():
        names = dst if isinstance(dst, tuple) else (dst,)
        shape = list(state[names[0]].shape)
        shape[0] *= len(names)  # a fused qkv: three (dim, ...) tensors stacked
        assert all(state[n].shape == state[names[0]].shape for n in names), src
        assert shape == reference[src], src
        covered += names
    assert sorted(covered) == sorted(state)


def test_released_file_loads_by_name_and_every_misfit_is_named(tmp_path):
    torch.manual_seed(0)
    model = build_model(SMALL)
    released = released_state(model, SMALL)
    path = tmp_path / "depth_anything_v2_small.pth"
    torch.save(released, path)
    loaded = DepthAnythingV2.from_file(path, SMALL)
    for name, tensor in loaded.model.state_dict().items():
        torch.testing.assert_close(tensor, model.state_dict()[name], rtol=0, atol=0, msg=name)
    extra = {**released, "pretrained.register_tokens": torch.zeros(1, 4, 32)}
    with pytest.raises(ValueError, match=r"1 unexpected \(e.g. \['pretrained.register_tokens'"):
        released_to_hf(extra, SMALL)
    short = {k: v for k, v in released.items() if k != "depth_head.scratch.layer4_rn.weight"}
    with pytest.raises(ValueError, match=r"1 missing \(e.g. \['depth_head.scratch.layer4_rn"):
        released_to_hf(short, SMALL)
    with pytest.raises(RuntimeError, match="size mismatch"):  # a file of another width
        DepthAnythingV2.from_file(path, Layout(**{**SMALL.__dict__, "features": 24}))


def test_input_size_keeps_the_aspect_in_multiples_of_14():
    assert input_size_of(1080, 1920) == (518, 924)  # the Femto Bolt's colour image
    assert input_size_of(480, 640) == (518, 686)  # 690.7 to the nearest multiple
    assert input_size_of(518, 518) == (518, 518)
    h, w = input_size_of(100, 333, 70)
    assert h >= 70 and h % 14 == 0 and w % 14 == 0 and abs(w / h - 3.33) < 0.3


def test_positional_embeddings_follow_dinov2s_resampling():
    """On its own grid the embeddings are used as they are; elsewhere they are resampled to the
    patch grid (here 5x5 -> 5x7), the class token's untouched."""
    torch.manual_seed(1)
    emb = build_model(SMALL).backbone.embeddings
    tokens = torch.zeros(1, 26, 32)
    assert emb.interpolate_pos_encoding(tokens, 70, 70) is emb.position_embeddings
    out = emb.interpolate_pos_encoding(torch.zeros(1, 36, 32), 70, 98)
    assert out.shape == (1, 36, 32)
    torch.testing.assert_close(out[:, 0], emb.position_embeddings[:, 0])


def test_refiner_runs_the_architecture_and_fits_the_sensor(tmp_path):
    """The released-layout file through make_refiner's loading code on a 120x160 capture: the
    disparity at the image's size, the RANSAC fit's refined depth on its inliers within the
    fit's band of the sensor's disparity."""
    torch.manual_seed(2)
    path = tmp_path / "da2.pth"
    torch.save(released_state(build_model(SMALL), SMALL), path)
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:120, 0:160]
    rgb = np.stack([xx * 1.5, yy * 2.0, 255 - xx], -1).clip(0, 255).astype(np.uint8)
    rgb = (rgb + rng.integers(0, 20, rgb.shape)).clip(0, 255).astype(np.uint8)
    sensor = (0.8 + 0.004 * yy).astype(np.float32)  # a floor plane, far at the bottom
    sensor[rng.random(sensor.shape) < 0.1] = 0.0    # holes
    refiner = DepthAnythingV2Refiner(path, layout=SMALL, input_size=70, iterations=200,
                                     threshold=0.02, seed=0)
    assert isinstance(refiner.model, DepthAnythingV2)
    disparity = refiner.predict(rgb)
    assert disparity.shape == (120, 160) and disparity.dtype == np.float64
    assert np.isfinite(disparity).all() and (disparity >= 0).all()
    out = refiner(rgb, sensor)
    assert out.depth.shape == (120, 160) and out.depth.dtype == np.float32
    assert np.isfinite(out.scale) and np.isfinite(out.shift) and out.inliers.any()
    fitted = out.scale * disparity + out.shift
    band = np.abs(fitted - 1.0 / np.where(sensor > 0, sensor, np.inf))[out.inliers]
    assert band.max() <= 0.02 + 1e-9
    ok = fitted > 0
    np.testing.assert_allclose(out.depth[ok], 1.0 / fitted[ok], rtol=1e-5)
    assert (out.depth[~ok] == 0).all()

    # the same file through the capture config's keys
    model = {"encoder": "vits", "features": 64, "out_channels": [48, 96, 192, 384],
             "input_size": 518}
    with pytest.raises(ValueError, match=r"not a Depth Anything V2 state dict of this layout "
                                         r"\(Layout\(embed_dim=384"):
        make_refiner("depth_anything_v2", checkpoint=path, model=model)
    with pytest.raises(ValueError, match="encoder 'vitg' is not supported"):
        make_refiner("depth_anything_v2", checkpoint=path, model={**model, "encoder": "vitg"})
