"""Reading the network weights and model record of a checkpoint file, without building the
model: a Lightning checkpoint (`hyper_parameters.model`, `state_dict` with `net.` keys), an
exported `model.pt` (`{"model", "name", "config"}`) or a released `{"model": state_dict}`."""

from __future__ import annotations

from pathlib import Path

import torch


def checkpoint_model_name(path: str | Path) -> str | None:
    """The model name recorded in a Lightning checkpoint or an exported weights file."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if "hyper_parameters" in ckpt:
        return ckpt["hyper_parameters"]["model"].get("name")
    return ckpt.get("name")


def read_net_state(path: str | Path) -> tuple[dict | None, dict]:
    """(the recorded model config or None, the network's state dict) of a Lightning checkpoint,
    an exported weights file or a released checkpoint (a dict with key `model`)."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if "state_dict" in ckpt and "hyper_parameters" in ckpt:
        return ckpt["hyper_parameters"]["model"], {
            k[4:]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    if "model" in ckpt:
        return ckpt.get("config"), ckpt["model"]
    raise ValueError(f"{path}: neither a Lightning checkpoint nor a dict with key 'model'")
