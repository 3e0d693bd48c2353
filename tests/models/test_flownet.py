"""The flow networks: output shape, the published layout and its module names, features."""

import pytest
import torch
from tests.models.conftest import TINY_NET, save_flownet

from vitacman.models.flowbot3d import FlowBot3DNet
from vitacman.models.flownet import FlowNet, build_flownet
from vitacman.models.nets import build_net


def cloud(B=2, N=512):
    g = torch.Generator().manual_seed(0)
    return (torch.randn(B, N, 3, generator=g) * 0.3 + torch.tensor([0, 0, 1.2]),
            torch.nn.functional.normalize(torch.randn(B, N, 3, generator=g), dim=-1),
            (torch.rand(B, N, generator=g) > 0.6).float())


@pytest.mark.parametrize("features", [["mask", "normals"], ["mask"]])
def test_output_shape_and_input_channels(features):
    net = build_flownet({**TINY_NET, "in_features": features})
    points, normals, mask = cloud()
    assert net(points, normals, mask).shape == (2, 512, 3)
    assert net.features(normals, mask).shape == (2, 512, 1 + 3 * ("normals" in features))


def test_published_layout_module_names_and_centroids():
    net = FlowNet()
    top = {name for name, _ in net.named_children()}
    assert top == {"sa1", "sa2", "sa3", "sa4", "fp4", "fp3", "fp2", "fp1", "mlp_out"}
    assert [net.sa1.radii, net.sa2.radii, net.sa3.radii, net.sa4.radii] == [
        [0.05, 0.1], [0.1, 0.2], [0.2, 0.4], [0.4, 0.8]]
    assert net.sa1.nsamples == [16, 32]
    # the published weight layouts: 1x1 Conv2d in set abstraction, Conv1d in propagation/head
    state = net.state_dict()
    assert state["sa1.mlps.0.0.weight"].shape == (16, 4 + 3, 1, 1)
    assert state["sa4.mlps.1.6.weight"].shape == (512, 384, 1, 1)
    assert state["fp1.mlp.0.weight"].shape == (128, 256 + 4, 1)
    assert state["mlp_out.0.weight"].shape == (128, 128, 1)
    assert state["mlp_out.4.weight"].shape == (3, 128, 1) and state["mlp_out.4.bias"].shape == (3,)
    assert sum(p.numel() for p in net.parameters()) == 3_025_187


def test_centroid_counts_are_n_over_4_16_64_256():
    net = build_flownet(TINY_NET)
    xyz, feats, sizes = torch.rand(1, 8192, 3), torch.zeros(1, 8192, 4), []
    for i in range(1, 5):
        xyz, feats = getattr(net, f"sa{i}")(xyz, feats)
        sizes.append(xyz.shape[1])
    assert sizes == [2048, 512, 128, 32]


def test_translation_invariance_from_centring():
    net = build_flownet(TINY_NET).eval()
    points, normals, mask = cloud()
    with torch.no_grad():
        a = net(points, normals, mask)
        b = net(points + torch.tensor([0.3, -0.2, 0.5]), normals, mask)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_normals_matter_only_on_the_movable_mask():
    net = build_flownet(TINY_NET).eval()
    points, normals, mask = cloud()
    other = torch.where(mask[..., None] > 0, normals, -normals)
    with torch.no_grad():
        torch.testing.assert_close(net(points, normals, mask), net(points, other, mask))


def test_a_geometry_computed_once_gives_each_net_its_own_flow_exactly():
    """The point operations depend on the points alone: a geometry computed by one net, fed to
    another of the same geometry key (other features, other weights), gives exactly the flow
    that net computes by itself; a net of other radii has another key."""
    net = build_flownet(TINY_NET).eval()
    torch.nn.init.normal_(net.mlp_out[-1].weight)
    other = FlowBot3DNet(sa=TINY_NET["sa"], fp=TINY_NET["fp"], head=TINY_NET["head"]).eval()
    torch.nn.init.normal_(other.mlp_out[-1].weight)
    points, normals, mask = cloud()
    assert other.geometry_key == net.geometry_key
    with torch.no_grad():
        geometry = net.geometry(points)
        for n in (net, other):
            alone = n(points, normals, mask)
            assert alone.abs().max() > 0
            assert torch.equal(n(points, normals, mask, geometry=geometry), alone)
    wider = [{**level, "radii": [2 * r for r in level["radii"]]} for level in TINY_NET["sa"]]
    assert build_flownet({**TINY_NET, "sa": wider}).geometry_key != net.geometry_key


def test_flowbot3d_net_and_kinds():
    assert isinstance(build_net({"name": "fb", "kind": "flowbot3d", "net": TINY_NET}),
                      FlowBot3DNet)
    assert build_net({"name": "fb", "kind": "flowbot3d", "net": {}}).in_features == ("mask",)
    with pytest.raises(ValueError, match="unknown kind"):
        build_net({"name": "x", "kind": "nope", "net": {}})


def test_released_style_state_dict_loads_weights_only(tmp_path):
    net = build_flownet(TINY_NET)
    torch.save({"model": net.state_dict()}, tmp_path / "released.pt")
    state = torch.load(tmp_path / "released.pt", weights_only=True)["model"]
    fresh = build_flownet(TINY_NET)
    fresh.load_state_dict(state)  # strict: every name matches
    assert any(k.startswith("sa1.") for k in state) and any(k.startswith("mlp_out.") for k in state)


def test_memoized_predictions_are_shared_by_predictors_of_one_net(tmp_path):
    """A study's trials each build the method again: with memoize, the second predictor of the
    same checkpoint returns the first one's prediction; without, it predicts the same again."""
    import numpy as np

    from vitacman.models.flow_predictor import network_flow

    config = {"name": "flownet", "kind": "vitacman", "net": TINY_NET}
    ckpt = tmp_path / "model.pt"
    torch.save({"model": build_net(config).state_dict(), "name": "flownet", "config": config},
               ckpt)
    gen = np.random.default_rng(0)
    view = {"sample_id": "v0", "points": gen.random((700, 3), dtype=np.float32),
            "normals": gen.standard_normal((700, 3)).astype(np.float32),
            "movable": (gen.random(700) < 0.4).astype(np.int64)}
    first = network_flow(ckpt, "flownet", 256, memoize=True)(view, 1)
    again = network_flow(ckpt, "flownet", 256, memoize=True)(view, 1)
    fresh = network_flow(ckpt, "flownet", 256)(view, 1)
    assert again is first and fresh is not first
    np.testing.assert_array_equal(fresh, first)
    # without memoize, only the latest prediction of the net is shared
    assert network_flow(ckpt, "flownet", 256)(view, 1) is fresh
    network_flow(ckpt, "flownet", 256)(view, 0)
    assert network_flow(ckpt, "flownet", 256)(view, 1) is not fresh
    other_part = network_flow(ckpt, "flownet", 256, memoize=True)(view, 0)
    assert other_part is not first


def test_the_parts_of_a_view_and_the_nets_fed_its_deals_share_one_geometry(tmp_path,
                                                                            monkeypatch):
    """Two nets of one geometry key predicting two parts of a view compute the point
    operations once; every flow is exactly the one predicted with nothing shared."""
    import numpy as np

    from vitacman.models import flow_predictor
    from vitacman.models.flownet import FlowNet

    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    save_flownet(a, seed=0)
    save_flownet(b, seed=1)
    gen = np.random.default_rng(0)
    view = {"points": gen.random((700, 3), dtype=np.float32),
            "normals": gen.standard_normal((700, 3)).astype(np.float32),
            "movable": gen.integers(0, 3, 700)}
    nets = [flow_predictor.network_flow(c, "flownet", 256, passes=2) for c in (a, b)]

    def unshared(net, k):
        flow_predictor._GEOMETRY.clear()
        return net(view, k)

    expected = {(i, k): unshared(net, k) for i, net in enumerate(nets) for k in (1, 2)}
    calls = []
    original = FlowNet.geometry
    monkeypatch.setattr(FlowNet, "geometry", lambda self, p: calls.append(1) or original(self, p))
    flow_predictor._GEOMETRY.clear()
    for k in (1, 2):
        for i, net in enumerate(nets):
            np.testing.assert_array_equal(net(view, k), expected[i, k])
    assert len(calls) == 1
    assert np.abs(expected[0, 1] - expected[1, 1]).max() > 1e-3  # the nets do differ
    moved = {**view, "points": view["points"] + np.float32(0.1)}  # other points: computed anew
    nets[0](moved, 1)
    assert len(calls) == 2
    # the clouds (2 passes x 3 chunks) in batches of 4: each batch its geometry, the same flow
    monkeypatch.setattr(flow_predictor, "BATCH_CLOUDS", 4)
    flow_predictor._GEOMETRY.clear()
    np.testing.assert_allclose(nets[1](view, 2), expected[1, 2], rtol=1e-5, atol=1e-6)
    assert len(calls) == 4


def test_the_density_defaults_to_the_trained_one_and_another_is_said_in_one_warning(tmp_path):
    """num_points None: the density the file records (the paper's 8192 where it records none);
    a density other than the recorded one is used as asked, with one warning line."""
    import warnings

    from vitacman.models.checkpoints import trained_density
    from vitacman.models.flow_predictor import PAPER_DENSITY, check_density

    recorded, plain = tmp_path / "recorded.pt", tmp_path / "plain.pt"
    save_flownet(recorded, data={"num_points": 256})
    save_flownet(plain)
    assert trained_density(recorded) == 256 and trained_density(plain) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning where nothing differs
        assert check_density(recorded, None) == 256 and check_density(recorded, 256) == 256
        assert check_density(plain, None) == PAPER_DENSITY and check_density(plain, 64) == 64
    with pytest.warns(UserWarning, match="trained at 256 points a cloud, fed 1024") as caught:
        assert check_density(recorded, 1024) == 1024
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    # a run from before the file recorded it: its config.yaml beside the checkpoint says
    (tmp_path / "config.yaml").write_text("datamodule:\n  num_points: 512\n")
    assert trained_density(plain) == 512


def test_a_net_trained_on_part_windows_sees_only_the_window(tmp_path):
    """With the checkpoint's crop_margin, the predictor feeds the net the window around part k
    only: the points outside get zero flow, those inside what the net predicts on the window."""
    import numpy as np

    from vitacman.geometry import part_window
    from vitacman.models.flow_predictor import network_flow

    ckpt = tmp_path / "model.pt"
    save_flownet(ckpt, {**TINY_NET, "mask_output": False, "crop_margin": 0.0})
    gen = np.random.default_rng(0)
    points = gen.random((600, 3), dtype=np.float32)
    movable = (np.all(np.abs(points - 0.5) < 0.2, axis=1)).astype(np.int64)
    view = {"points": points, "normals": gen.standard_normal((600, 3)).astype(np.float32),
            "movable": movable}
    flow = network_flow(ckpt, "flownet", 128)(view, 1)
    window = part_window(points, movable == 1, 0.0)
    assert 0 < window.sum() < len(points)
    assert np.all(flow[~window] == 0) and np.all(np.abs(flow[window]).sum(1) > 0)


def test_several_passes_average_each_points_prediction_over_the_deals(tmp_path):
    """passes=3 deals the points three times (the first deal is the one-pass deal) and averages
    each point's three predictions; a point's prediction changes with its deal's other points."""
    import numpy as np

    from vitacman.models.flow_predictor import network_flow

    ckpt = tmp_path / "model.pt"
    net = save_flownet(ckpt)
    gen = np.random.default_rng(0)
    view = {"points": gen.random((500, 3), dtype=np.float32),
            "normals": gen.standard_normal((500, 3)).astype(np.float32),
            "movable": (gen.random(500) < 0.4).astype(np.int64)}

    def one_deal(rng_seed) -> np.ndarray:  # the points dealt into two chunks of 256, by hand
        order = np.resize(np.random.default_rng(rng_seed).permutation(500), 512).reshape(2, 256)
        with torch.no_grad():
            flow = net.eval()(torch.from_numpy(view["points"][order]),
                              torch.from_numpy(view["normals"][order]),
                              torch.from_numpy(view["movable"][order] == 1))
        out = np.zeros((500, 3), np.float32)
        out[order.ravel()] = flow.reshape(-1, 3).numpy()
        return out

    deals = [one_deal(7), one_deal((7, 1)), one_deal((7, 2))]
    single = network_flow(ckpt, "flownet", 256, seed=7)(view, 1)
    averaged = network_flow(ckpt, "flownet", 256, seed=7, passes=3)(view, 1)
    tol = dict(rtol=1e-5, atol=1e-6)  # float32 set-abstraction sums in another batch order
    np.testing.assert_allclose(single, deals[0], **tol)
    np.testing.assert_allclose(averaged, np.mean(deals, axis=0), **tol)
    assert np.abs(deals[1] - deals[0]).max() > 1e-3  # the deals do differ
    with pytest.raises(ValueError, match="passes must be at least 1"):
        network_flow(ckpt, "flownet", 256, passes=0)


def test_a_list_of_checkpoints_is_an_ensemble_each_points_flow_the_nets_mean(tmp_path):
    """checkpoint=[a, b]: each point's flow is the mean of the two nets' flows on the same
    deals; a one-element list is that net alone; an empty list is an error."""
    import numpy as np
    from omegaconf import OmegaConf

    from vitacman.models.flow_predictor import network_flow

    ckpts = [tmp_path / "net0.pt", tmp_path / "net1.pt"]
    for seed, ckpt in enumerate(ckpts):
        save_flownet(ckpt, seed=seed)
    gen = np.random.default_rng(0)
    view = {"points": gen.random((400, 3), dtype=np.float32),
            "normals": gen.standard_normal((400, 3)).astype(np.float32),
            "movable": (gen.random(400) < 0.4).astype(np.int64)}
    a, b = (network_flow(c, "flownet", 128, seed=3, passes=2)(view, 1) for c in ckpts)
    assert np.abs(a - b).max() > 1e-3  # the nets do differ
    # as Hydra passes it: a ListConfig of path strings
    listed = OmegaConf.create([str(c) for c in ckpts])
    both = network_flow(listed, "flownet", 128, seed=3, passes=2)(view, 1)
    np.testing.assert_allclose(both, (a + b) / 2, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(network_flow([ckpts[0]], "flownet", 128, seed=3,
                                               passes=2)(view, 1), a)
    with pytest.raises(ValueError, match="empty list"):
        network_flow([], "flownet", 128)
