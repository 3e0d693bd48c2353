"""Where the Hydra configs live, the project's OmegaConf resolvers, and a compose helper.

The configs are the repository's `conf/` folder. `VITACMAN_CONF` points elsewhere (a copy of
`conf/` next to an installed package, say).
"""

from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

CONF_DIR = Path(os.environ.get("VITACMAN_CONF", Path(__file__).resolve().parents[2] / "conf"))
ROOT_DIR = CONF_DIR.parent


def register_resolvers() -> None:
    """Register `${vitacman.root:}` (the repository root); idempotent."""
    if not OmegaConf.has_resolver("vitacman.root"):
        OmegaConf.register_new_resolver("vitacman.root", lambda: str(ROOT_DIR))


def compose(config_name: str, overrides: list[str] | None = None) -> DictConfig:
    """Compose a primary config (e.g. "train") with command-line style overrides.

    The result carries the `hydra` node, so `${hydra:...}` interpolations resolve; it is what
    the entry point would see, without running it.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    register_resolvers()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = hydra_compose(config_name, overrides=overrides or [], return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    return cfg


register_resolvers()
