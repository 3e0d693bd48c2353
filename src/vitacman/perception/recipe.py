"""A trained recipe as one argument: the direction settings of a finished `vitacman-demo` run.

A seed folder of `vitacman-demo experiment=table_direction_*` (`outputs/<task>/seed<N>/`) holds
what a user of its nets needs: the `direction` stage's command names each learned method's
checkpoint(s), training density and passes (`eval.methods.<m>.<key>=<value>`), and the val
studies it read (`eval.hparams_from=[.../optimization_results.yaml]`) hold the settings chosen
on val (`best_params`, e.g. `eval.methods.vitacman.estimator.k`). `read_recipe` returns them
as overrides of a `method` config (conf/method/), in the order the stage applied them (the
studies' winners last).
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Collection, Mapping
from pathlib import Path

import yaml


def read_recipe(folder: str | Path, method: str) -> dict[str, object]:
    """{dotted key of a method config: value} that the run in `folder` scored `method` with;
    ValueError when the folder has no finished direction stage or that stage has no such
    learned method."""
    folder = Path(folder)
    stage = folder / "direction" / "stage.json"
    if not stage.is_file():
        raise ValueError(f"recipe={folder}: no {stage.relative_to(folder)} (a finished seed "
                         "folder of vitacman-demo experiment=table_direction_*, e.g. "
                         "outputs/table_direction_cpu/seed0)")
    prefix = f"eval.methods.{method}."
    tokens = dict(t.partition("=")[::2] for t in shlex.split(
        json.loads(stage.read_text())["command"])[1:])
    # the folder the run wrote (its paths below are moved to `folder`, wherever that is now)
    root = Path(tokens.get("hydra.run.dir", folder / "direction")).parent

    def here(path: str) -> str:
        return str(folder / Path(path).relative_to(root)) if Path(path).is_relative_to(root) \
            else path

    settings = {key.removeprefix(prefix): yaml.safe_load(text)
                for key, text in tokens.items() if key.startswith(prefix)}
    if "checkpoint" not in settings:
        raise ValueError(f"recipe={folder}: its direction stage scored no learned method "
                         f"{method!r} (direction=<method> names one with a flow net)")
    ckpt = settings["checkpoint"]
    settings["checkpoint"] = [here(c) for c in ckpt] if isinstance(ckpt, list) else here(ckpt)
    for study in yaml.safe_load(tokens.get("eval.hparams_from", "[]")) or []:
        best = (yaml.safe_load(Path(here(study)).read_text()) or {}).get("best_params", {})
        settings.update({k.removeprefix(prefix): v for k, v in best.items()
                         if k.startswith(prefix)})
    return settings


def apply_recipe(direction: Mapping, recipe: Mapping[str, object],
                 keep: Collection[str] = ()) -> tuple[dict, list[str]]:
    """`direction` (a plain method config) with the recipe's values set, except the dotted
    keys in `keep` (those the command line set); and the `key=value` lines it set."""
    out = json.loads(json.dumps(direction))  # a deep copy of plain data
    applied = []
    for key, value in recipe.items():
        if key in keep:
            continue
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
        applied.append(f"{key}={value}")
    return out, applied
