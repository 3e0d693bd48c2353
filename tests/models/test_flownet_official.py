"""model=flownet_official: the authors' released PartFlowNet, by layout and by computation."""

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from vitacman.config import CONF_DIR, ROOT_DIR
from vitacman.models.nets import build_net, load_flow_model, model_config

REFERENCE = ROOT_DIR.parent / "shared" / "reference" / "official_partflownet_keys.json"


def official_net() -> torch.nn.Module:
    return build_net(model_config("flownet_official"))


def released_state(seed: int = 0) -> dict:
    """A state dict of the official layout with random values (positive running variances)."""
    g = torch.Generator().manual_seed(seed)
    state = {}
    for name, tensor in official_net().state_dict().items():
        if name.endswith("num_batches_tracked"):
            state[name] = torch.tensor(7)
        elif name.endswith("running_var"):
            state[name] = torch.rand(tensor.shape, generator=g) + 0.5
        else:
            state[name] = 0.3 * torch.randn(tensor.shape, generator=g)
    return state


def test_layout_is_the_released_one():
    """211 tensors, 1,905,171 values, in the released registration order; against the shared
    reference (names and shapes computed from the authors' class) where it is present."""
    state = official_net().state_dict()
    assert len(state) == 211 and sum(v.numel() for v in state.values()) == 1_905_171
    assert "fp1.mlps.6.weight" in state and "mlp_out.6.bias" not in state
    if not REFERENCE.is_file():
        pytest.skip(f"reference keys not found at {REFERENCE}")
    reference = json.loads(REFERENCE.read_text())
    assert [(k, list(v.shape)) for k, v in state.items()] == list(reference.items())


def test_their_checkpoint_loads_with_its_config_from_conf(tmp_path):
    state = released_state()
    path = tmp_path / "partflownet.pth"
    torch.save({"model": {f"module.{k}": v for k, v in state.items()}}, path)  # a DDP save
    net = load_flow_model(path, expect_name="flownet_official")
    for name, tensor in net.state_dict().items():
        torch.testing.assert_close(tensor, state[name], rtol=0, atol=0)
    assert not net.training
    with pytest.raises(ValueError, match=r"partflownet.pth: does not fit model 'flownet'.*first"):
        load_flow_model(path, expect_name="flownet")
    state["fp2.mlps.0.weight"] = torch.zeros(256, 351, 1)
    bad = tmp_path / "bad.pth"
    torch.save({"model": state}, bad)
    with pytest.raises(ValueError, match=r"bad.pth.*fp2.mlps.0.weight is \(256, 351, 1\) in the "
                                         r"file, \(256, 352, 1\) in the model"):
        load_flow_model(bad, expect_name="flownet_official")


def _bn(x, sd, prefix):
    shape = (-1,) + (1,) * (x.dim() - 1)
    return ((x - sd[f"{prefix}.running_mean"].view(shape))
            / torch.sqrt(sd[f"{prefix}.running_var"].view(shape) + 1e-5)
            * sd[f"{prefix}.weight"].view(shape) + sd[f"{prefix}.bias"].view(shape))


def _mlp(x, sd, prefix, layers):
    """Conv (index 3i) + batch norm (3i + 1) + ReLU per layer on channel-first x (C, M)."""
    for i in range(layers):
        x = sd[f"{prefix}.{3 * i}.weight"].flatten(1) @ x
        x = torch.relu(_bn(x, sd, f"{prefix}.{3 * i + 1}"))
    return x


def _fps(xyz, n):
    chosen = [0]
    nearest = ((xyz - xyz[0]) ** 2).sum(1)
    for _ in range(1, n):
        chosen.append(int(nearest.argmax()))
        nearest = torch.minimum(nearest, ((xyz - xyz[chosen[-1]]) ** 2).sum(1))
    return chosen


def _sa(sd, level, xyz, feats, radii, nsamples):
    """pytorch3d's semantics, one centroid at a time: empty ball slots are the zero point with
    zero features; grouped features before the relative coordinates."""
    centroids = xyz[_fps(xyz, len(xyz) // 4)]
    scales = []
    for s, (radius, k) in enumerate(zip(radii, nsamples, strict=True)):
        pooled = []
        for c in centroids:
            inside = torch.nonzero(((xyz - c) ** 2).sum(1) <= radius ** 2).flatten()[:k]
            g_xyz = torch.zeros(k, 3, dtype=xyz.dtype)
            g_feat = torch.zeros(k, feats.shape[1], dtype=xyz.dtype)
            g_xyz[:len(inside)], g_feat[:len(inside)] = xyz[inside], feats[inside]
            grouped = torch.cat([g_feat, g_xyz - c], 1).T
            pooled.append(_mlp(grouped, sd, f"sa{level}.mlps.{s}", 3).amax(1))
        scales.append(torch.stack(pooled))
    return centroids, torch.cat(scales, 1)


def _fp(sd, level, xyz1, xyz2, feats1, feats2, layers):
    """3-NN weights 1/(squared distance + 1e-8); the skip features first."""
    if len(xyz2) == 1:
        interpolated = feats2.expand(len(xyz1), -1)
    else:
        d2, nn = ((xyz1[:, None] - xyz2[None]) ** 2).sum(-1).topk(3, largest=False)
        w = 1.0 / (d2 + 1e-8)
        interpolated = ((w / w.sum(1, keepdim=True))[..., None] * feats2[nn]).sum(1)
    return _mlp(torch.cat([feats1, interpolated], 1).T, sd, f"fp{level}.mlps", layers).T


def official_forward(sd, points, mask, normals):
    """The released PartFlowNet's forward as its code reads, on one centred cloud (N, 3)."""
    f0 = torch.cat([mask[:, None], normals * mask[:, None]], 1)
    levels = [(points, f0)]
    for level, radii in enumerate(((0.05, 0.1), (0.1, 0.2), (0.2, 0.4), (0.4, 0.8)), start=1):
        levels.append(_sa(sd, level, *levels[-1], radii, (16, 32)))
    h = levels[4][1]
    for level, layers in ((4, 2), (3, 2), (2, 2), (1, 3)):
        h = _fp(sd, level, levels[level - 1][0], levels[level][0], levels[level - 1][1], h,
                layers)
    h = _mlp(h.T, sd, "mlp_out", 2)
    return (sd["mlp_out.6.weight"].flatten(1) @ h).T


def test_it_computes_what_the_released_code_computes():
    """On 256 points (the released minimum: one centroid at the coarsest level), in float64."""
    sd = {k: v.double() if v.is_floating_point() else v for k, v in released_state(1).items()}
    net = official_net().double()
    net.load_state_dict(sd)
    net.eval()
    g = torch.Generator().manual_seed(2)
    points = torch.rand(256, 3, generator=g, dtype=torch.float64) * torch.tensor([0.8, 0.6, 0.3],
                                                                               dtype=torch.float64)
    points = points - points.mean(0)  # the released pipeline centres the cloud first
    mask = (points[:, 0] > 0).double()
    normals = torch.nn.functional.normalize(torch.randn(256, 3, generator=g, dtype=torch.float64),
                                            dim=1)
    with torch.no_grad():
        ours = net(points[None], normals[None], mask[None].bool())[0]
    want = official_forward(sd, points, mask, normals)
    assert want.abs().max() > 1e-3  # a non-trivial output
    torch.testing.assert_close(ours, want, rtol=1e-9, atol=1e-12)


def test_usable_as_the_vitacman_method_and_in_training(tmp_path):
    from vitacman.config import compose
    from vitacman.eval.methods import build_methods
    from vitacman.models.lightning import FlowModule

    path = tmp_path / "partflownet.pth"
    torch.save({"model": released_state()}, path)
    cfg = OmegaConf.to_container(compose("eval", [
        f"eval.methods.vitacman.checkpoint={path}", "eval.methods.vitacman.model=flownet_official",
        "eval.methods.vitacman.num_points=256"]).eval.methods, resolve=True)
    methods, skipped = build_methods(cfg)
    vitacman = next(m for m in methods if m.name == "vitacman")
    rng = np.random.default_rng(0)
    view = {"points": rng.uniform(-0.3, 0.3, (300, 3)).astype(np.float32),
            "normals": np.tile(np.float32([0, 0, -1]), (300, 1)),
            "movable": (np.arange(300) % 2).astype(np.int16)}
    flow = vitacman.flow(view, 1)
    assert flow.shape == (300, 3) and np.isfinite(flow).all() and np.abs(flow).max() > 0
    train = compose("train", ["model=flownet_official"])
    module = FlowModule(OmegaConf.to_container(train.model, resolve=True))
    out = module(torch.rand(2, 256, 3), torch.rand(2, 256, 3), torch.rand(2, 256) > 0.5)
    (out - 0.01).square().sum().backward()  # the head starts at zero: its gradient comes first
    assert module.net.mlp_out[-1].weight.grad.abs().sum() > 0
    assert (CONF_DIR / "model" / "flownet_official.yaml").is_file()
