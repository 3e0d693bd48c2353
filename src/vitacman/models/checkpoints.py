"""Reading the network weights and model record of a checkpoint file, without building the
model: a Lightning checkpoint (`hyper_parameters.model`, `state_dict` with `net.` keys), an
exported `model.pt` (`{"model", "name", "config"}`) or a released `{"model": state_dict}`."""

from __future__ import annotations

from pathlib import Path

import torch


def load_checkpoint_file(path: str | Path) -> dict:
    """`torch.load(path, weights_only=True)` on the CPU; ValueError naming the file when it is
    not a checkpoint (a text file, a truncated download, a pickle of arbitrary objects)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises many kinds for a non-checkpoint
        first = str(err).strip().splitlines()[0][:120] if str(err).strip() else ""
        raise ValueError(f"{path}: not a readable torch checkpoint ({type(err).__name__}"
                         f"{': ' + first if first else ''})") from None
    if not isinstance(ckpt, dict):
        raise ValueError(f"{path}: holds a {type(ckpt).__name__}, not a checkpoint dict")
    return ckpt


def checkpoint_model_name(path: str | Path) -> str | None:
    """The model name recorded in a Lightning checkpoint or an exported weights file."""
    return recorded_model_name(load_checkpoint_file(path))


def recorded_model_name(ckpt: dict) -> str | None:
    """The model name a loaded checkpoint (`load_checkpoint_file`) records."""
    if "hyper_parameters" in ckpt:
        return ckpt["hyper_parameters"]["model"].get("name")
    return ckpt.get("name")


#: key prefixes that wrappers add to a released state dict (DDP, torch.compile)
WRAPPER_PREFIXES = ("module.", "_orig_mod.")


def read_net_state(path: str | Path) -> tuple[dict | None, dict]:
    """(the recorded model config or None, the network's state dict) of a Lightning checkpoint,
    an exported weights file or a released checkpoint (a dict with key `model`; wrapper
    prefixes such as DDP's `module.` are removed)."""
    ckpt = load_checkpoint_file(path)
    if "state_dict" in ckpt and "hyper_parameters" in ckpt:
        return ckpt["hyper_parameters"]["model"], {
            k[4:]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    if "model" in ckpt:
        state = dict(ckpt["model"])
        for prefix in WRAPPER_PREFIXES:
            if state and all(k.startswith(prefix) for k in state):
                state = {k[len(prefix):]: v for k, v in state.items()}
        return ckpt.get("config"), state
    raise ValueError(f"{path}: neither a Lightning checkpoint nor a dict with key 'model'")


def trained_density(path: str | Path) -> int | None:
    """The points per cloud the net of a checkpoint or exported weights file was trained at:
    as the file records it, else as the training run's `config.yaml` beside it says (runs
    from before the file recorded it), else None (a released checkpoint)."""
    ckpt = load_checkpoint_file(path)
    data = (ckpt.get("hyper_parameters", {}).get("data") if "state_dict" in ckpt
            else ckpt.get("data")) or {}
    if data.get("num_points"):
        return int(data["num_points"])
    run_config = Path(path).parent / "config.yaml"
    if run_config.is_file():
        from omegaconf import OmegaConf

        points = OmegaConf.select(OmegaConf.load(run_config), "datamodule.num_points")
        return int(points) if isinstance(points, int) else None
    return None


def check_state(net: torch.nn.Module, state: dict, path: str | Path, model: str,
                held: str | None = None) -> None:
    """ValueError naming the file, the model expected (`model`, the one `net` is), the model the
    file holds (`held`, when it records one) and the first tensor that is missing, unexpected or
    of another shape, when `state` does not fit `net` exactly."""
    want = net.state_dict()
    missing = [k for k in want if k not in state]
    extra = [k for k in state if k not in want]
    shapes = [k for k in want if k in state and tuple(state[k].shape) != tuple(want[k].shape)]
    if not (missing or extra or shapes):
        return
    if shapes:
        k = shapes[0]
        first = f"{k} is {tuple(state[k].shape)} in the file, {tuple(want[k].shape)} in the model"
    else:
        first = f"missing {missing[0]}" if missing else f"unexpected {extra[0]}"
    holds = f", it holds {held!r}" if held and held != model else ""
    raise ValueError(f"{path}: does not fit model {model!r}{holds} ({len(missing)} tensors "
                     f"missing, {len(extra)} unexpected, {len(shapes)} of another shape; "
                     f"first: {first})")
