"""Shared test fixtures: seeded generators and the real PartNet-Mobility fixture location."""

from __future__ import annotations

import os

import numpy as np
import pytest

# The suite asserts Hydra's default error reporting (one line, no traceback) in the entry
# points it runs as subprocesses; a developer's HYDRA_FULL_ERROR=1 must not change that.
os.environ.pop("HYDRA_FULL_ERROR", None)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def partnet_dir():
    """The real PartNet-Mobility object 45780 (storage furniture, two doors, two handles), or
    a clean skip where the shared folder is absent."""
    from pathlib import Path

    from vitacman.config import ROOT_DIR

    root = Path(os.environ.get("VITACMAN_PARTNET_DIR",
                               ROOT_DIR.parent / "shared" / "assets" / "partnet_mobility"))
    folder = root / "45780"
    if not (folder / "mobility.urdf").exists():
        pytest.skip(f"PartNet-Mobility fixture not found at {folder} (set VITACMAN_PARTNET_DIR)")
    return folder


@pytest.fixture(scope="session")
def partnet_public_dir():
    """The 115 real PartNet-Mobility objects without GAPartNet files (one folder each), or a
    clean skip where the shared folder is absent (set VITACMAN_PARTNET_PUBLIC_DIR)."""
    from pathlib import Path

    from vitacman.config import ROOT_DIR

    root = Path(os.environ.get("VITACMAN_PARTNET_PUBLIC_DIR", ROOT_DIR.parent / "shared"
                               / "assets" / "partnet_mobility_public"))
    if not root.is_dir():
        pytest.skip(f"real PartNet-Mobility objects not found at {root} "
                    "(set VITACMAN_PARTNET_PUBLIC_DIR)")
    return root


@pytest.fixture(scope="session")
def renderer():
    """Skip cleanly when SAPIEN has no rendering device (no GPU and no software driver)."""
    sim = pytest.importorskip("vitacman.sim")
    try:
        sim.check_rendering()
    except sim.RenderingUnavailable as err:
        pytest.skip(str(err))
    return sim


# The demo at the smallest size that still exercises every stage: four categories (two train,
# two held out) of three objects, one 160x120 view each, one epoch per model, one rollout part.
TINY_DEMO = {
    "demo.assets.per_category": 3,
    "demo.assets.overrides": ["assets.categories=[microwave,storage_furniture,door,table]"],
    "demo.dataset.overrides": ["dataset=smoke", "dataset.views_per_object=1",
                               "dataset.max_objects_per_split_category=null",
                               "dataset.n_shards=1", "dataset.max_points=2048",
                               "render.width=160", "render.height=120"],
    "demo.train.num_points": 256,
    "demo.train.overrides": ["trainer.max_epochs=1"],
    "demo.select.overrides": ["hydra.sweeper.n_trials=2", "eval.protocol.min_handle_pixels=1",
                              "eval.progress=false"],
    "demo.direction.overrides": ["eval.progress=false", "eval.diagnose_flow=true"],
    "demo.partnet.dataset_overrides": ["dataset=smoke", "dataset.views_per_object=2",
                                       "dataset.n_shards=1", "dataset.max_points=2048",
                                       "render.width=160", "render.height=120"],
    "demo.partnet.overrides": ["eval.progress=false", "eval.protocol.min_handle_pixels=1"],
    "demo.rollout.overrides": ["eval.max_parts=1", "eval.controllers=[tacman,open_loop]",
                               "eval.oracle_rotated_deg=[30]", "eval.control.max_steps=250",
                               "eval.control.controllers.tacman.step=5.0e-4",
                               "eval.gif.every=25", "eval.progress=false"],
}


def tiny_demo_config(root, overrides=(), check_types=False):
    from omegaconf import OmegaConf

    from vitacman.config import compose

    cfg = compose("demo", [*overrides, f"demo.root={root}"], check_types=check_types)
    for key, value in TINY_DEMO.items():
        OmegaConf.update(cfg, key, value, merge=False)
    return cfg


@pytest.fixture(scope="session")
def tiny_demo(renderer, tmp_path_factory):
    """A finished tiny demo run (its stage folders hold a dataset, three trained checkpoints,
    the direction table and rollouts) shared by the demo and experiment tests."""
    from vitacman.demo import run_demo

    cfg = tiny_demo_config(tmp_path_factory.mktemp("demo"))
    return cfg, run_demo(cfg, log=lambda line: None)
