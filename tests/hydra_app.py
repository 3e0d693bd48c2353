"""A minimal task on the project's own configs, for tests of run directories and launchers.

It writes the job's seed and task name into its Hydra run directory.
"""

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from vitacman.config import CONF_DIR


@hydra.main(config_path=str(CONF_DIR), config_name="eval", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = Path(HydraConfig.get().runtime.output_dir)
    (out / "job.json").write_text(json.dumps({"seed": cfg.seed, "task": cfg.task_name,
                                              "split": cfg.eval.split}))


if __name__ == "__main__":
    main()
