"""The jobs of a Hydra multirun that are shards of one table (`eval.shard` of `eval.num_shards`):
how the rollout and direction runs tell them apart when they merge."""

from __future__ import annotations

from pathlib import Path


def sweep_label(folder: Path) -> str:
    """A multirun job's overrides without its shard (`.hydra/overrides.yaml`), joined by
    commas: the jobs with one label are the shards of one table."""
    from omegaconf import OmegaConf

    file = Path(folder) / ".hydra" / "overrides.yaml"
    overrides = OmegaConf.to_container(OmegaConf.load(file)) if file.is_file() else []
    return ",".join(o for o in overrides if not o.startswith(("eval.shard=", "eval.num_shards=")))
