"""Training on a dataset rendered by the project's own builder (SAPIEN): 6 procedural objects
(microwaves and storage furniture; 4 train, 2 val), 4 views each at 160x120."""

import csv
import math
from pathlib import Path

import pytest
import torch
from tests.models.conftest import train_overrides

from vitacman.config import compose
from vitacman.data.datamodule import FlowPartDataset, collate_clouds
from vitacman.models.losses import vitacman_flow_loss
from vitacman.models.nets import load_flow_model
from vitacman.models.train import run_training

sim = pytest.importorskip("vitacman.sim")


@pytest.fixture(scope="module")
def rendered_dataset(tmp_path_factory, renderer) -> Path:
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.data.builder import build_config, run_build

    assets = tmp_path_factory.mktemp("assets")
    index = procedural_catalog(assets, ["microwave", "storage_furniture"], 3).index_json
    root = tmp_path_factory.mktemp("rendered")
    dataset, render = build_config(index, root, "render.width=160", "render.height=120",
                                   "dataset.n_shards=1", "dataset.views_per_object=4",
                                   "dataset.max_points=2048", "dataset.min_visible_points=50",
                                   "dataset.max_objects_per_split_category=null",
                                   "dataset.splits=[train,val]")
    manifest = run_build(dataset, render, seed=0, shard=None, progress=False)
    assert manifest["counts"]["by_split"]["val"] > 0
    return root


def metrics(run_dir: Path) -> list[dict]:
    with open(run_dir / "csv" / "version_0" / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_training_on_a_rendered_dataset(rendered_dataset, tmp_path):
    cfg = compose("train", train_overrides(rendered_dataset, tmp_path, epochs=10)
                  + ["model.optim.lr=3e-3", "datamodule.batch_size=8"])
    result = run_training(cfg)
    net = load_flow_model(result.weights, expect_name="flownet")
    rows = metrics(tmp_path)
    train = [float(r["train/loss_epoch"]) for r in rows if r.get("train/loss_epoch")]
    val = [r for r in rows if r.get("val/loss")]
    assert len(train) == 10 and len(val) == 10
    for r in val:
        assert all(math.isfinite(float(r[k])) for k in ("val/loss", "val/magnitude",
                                                        "val/direction", "val/epe",
                                                        "val/angle_deg"))
    # the training views' loss: well below a zero prediction's and falling
    ds = FlowPartDataset(rendered_dataset / "manifest.json", "train", 512, seed=0)
    batch = collate_clouds([ds[i] for i in range(len(ds))])
    zero = vitacman_flow_loss(torch.zeros_like(batch["flow"]), batch["flow"])["loss"].item()
    assert train[-1] < 0.8 * zero and train[-1] < train[0], (train, zero)
    with torch.no_grad():
        pred = net(batch["points"], batch["normals"], batch["mask"])
    assert torch.isfinite(pred).all() and pred[batch["mask"] == 0].abs().max() == 0
