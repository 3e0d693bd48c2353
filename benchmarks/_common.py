"""Shared set-up of the benchmarks: procedural objects and small datasets in a temporary folder."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from vitacman.assets.catalog import build_catalog
from vitacman.config import compose


def make_index(root: Path, categories: str, per_category: int) -> Path:
    """Procedural objects of the given categories ("[a,b]") and their asset index."""
    cfg = compose("assets", [f"assets.output_dir={root}", f"assets.per_category={per_category}",
                             f"assets.categories={categories}", "assets.progress=false"])
    result = build_catalog(OmegaConf.to_container(cfg.assets, resolve=True),
                           OmegaConf.to_container(cfg.split, resolve=True), 0)
    return Path(result.index_json)


def build_config(index: Path, root: Path, *overrides: str) -> tuple[dict, dict]:
    """(dataset, render) config dicts of `vitacman-build` for an index and a dataset root."""
    cfg = compose("build", [f"dataset.root={root}", f"dataset.assets_index={index}",
                            *overrides])
    return (OmegaConf.to_container(cfg.dataset, resolve=True),
            OmegaConf.to_container(cfg.render, resolve=True))
