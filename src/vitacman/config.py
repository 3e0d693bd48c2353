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


def _kind(value) -> str | None:
    """The type class an override must keep: number, boolean, list, mapping (None: any)."""
    from omegaconf import DictConfig, ListConfig

    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "an integer" if isinstance(value, int) else "a number"
    if isinstance(value, ListConfig | list | tuple):
        return "a list"
    if isinstance(value, DictConfig | dict):
        return "a mapping"
    return None  # strings and nulls take anything


def check_override_types(cfg: DictConfig) -> None:
    """At an entry point's start: ValueError naming the first command-line override whose value
    is of another type than its key's default (a number given text, a list given a number...).

    The defaults are the primary config composed with the same config-group choices and none of
    the value overrides; a null override and a null default take anything; keys under
    `trainer.`, `logger.` and `callbacks.` are Lightning's to check (`devices` takes 1, "auto"
    or a list). Inside a running Hydra app only."""
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser

    hc = HydraConfig.get()
    overrides = OverridesParser.create().parse_overrides(list(hc.overrides.task))
    groups, values = [], []
    for o, text in zip(overrides, hc.overrides.task, strict=True):
        key = o.key_or_group
        if key.startswith(("hydra", "trainer.", "logger.", "callbacks.")) or o.is_delete():
            continue
        is_group = (CONF_DIR / key.split("@")[0]).is_dir()
        (groups if is_group else values).append((key, text, o.is_add()))
    base = hydra.compose(hc.job.config_name, overrides=[text for _, text, _ in groups])
    for key, text, added in values:
        if added:
            continue
        try:
            default = OmegaConf.select(base, key)
            value = OmegaConf.select(cfg, key)
        except Exception:  # noqa: BLE001 - an interpolation that needs the run: not checked
            continue
        if value is None:
            continue
        want, got = _kind(default), _kind(value)
        if want is None or want == got or (want == "a number" and got == "an integer"):
            continue  # an integer where the default is a float is fine, not the reverse
        raise ValueError(f"{key} must be {want}, got {value!r} (its default is {default!r}); "
                         f"from the override {text!r}")
