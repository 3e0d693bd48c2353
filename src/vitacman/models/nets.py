"""The flow networks from their configs and their files, without Lightning: what
`vitacman-infer`, the benchmark and the rollouts load (importing Lightning costs seconds of
start-up that a loaded net does not need; `vitacman.models.lightning` trains them)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch

from vitacman.models.checkpoints import check_state, read_net_state
from vitacman.models.flowbot3d import build_flowbot3d
from vitacman.models.flownet import build_flownet

KINDS = {"vitacman": build_flownet, "flowbot3d": build_flowbot3d}


def build_net(model: Mapping) -> torch.nn.Module:
    """The network of a model config (`name`, `kind`, `net`). `net.crop_margin` (null: the
    whole scene) is not a layer but what the net sees: kept as the attribute `crop_margin`, read
    by the datamodule's config and by `network_flow`, so a checkpoint carries it."""
    kind = model.get("kind", "vitacman")
    if kind not in KINDS:
        raise ValueError(f"model {model.get('name')!r}: unknown kind {kind!r}; "
                         f"known {sorted(KINDS)}")
    net_cfg = dict(model.get("net") or {})
    crop_margin = net_cfg.pop("crop_margin", None)
    net = KINDS[kind](net_cfg)
    net.crop_margin = None if crop_margin is None else float(crop_margin)
    return net


def model_config(name: str) -> dict:
    """The model config `conf/model/<name>.yaml` (name, kind, net; its defaults list merged),
    for a checkpoint that records none, such as the authors' released `{"model": ...}`."""
    from omegaconf import OmegaConf

    from vitacman.config import CONF_DIR

    path = CONF_DIR / "model" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONF_DIR / "model").glob("*.yaml"))
        raise ValueError(f"no model config {name!r} (conf/model/{name}.yaml); known: {known}")
    own = OmegaConf.load(path)
    defaults = list(own.pop("defaults", None) or [])
    if "_self_" not in defaults:
        defaults.append("_self_")
    merged = OmegaConf.create()
    for entry in defaults:  # sibling model configs, as Hydra merges them
        merged = OmegaConf.merge(merged, own if entry == "_self_" else model_config(entry))
    data = OmegaConf.to_container(merged, resolve=False)
    return {k: data[k] for k in ("name", "kind", "net") if k in data}


def load_flow_model(path: str | Path, model: Mapping | None = None,
                    expect_name: str | None = None) -> torch.nn.Module:
    """A network in eval mode from a Lightning checkpoint, an exported file or a released
    checkpoint (a dict with key `model`; its model is `model` or, when that is not given,
    `conf/model/<expect_name>.yaml`). ValueError when the file holds another model than
    `expect_name`, or weights that do not fit it (naming the first tensor)."""
    config, state = read_net_state(path)
    config = config or model or (model_config(expect_name) if expect_name else None)
    if config is None:
        raise ValueError(f"{path}: records no model config; pass model=...")
    name = config.get("name")
    if expect_name is not None and name is not None and name != expect_name:
        raise ValueError(f"{path}: a checkpoint of model {name!r}, not {expect_name!r}")
    net = build_net(config)
    check_state(net, state, path, name or "?")
    net.load_state_dict(state)
    return net.eval()
