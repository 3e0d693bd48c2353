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


def compose(config_name: str, overrides: list[str] | None = None,
            check_types: bool = False) -> DictConfig:
    """Compose a primary config (e.g. "train") with command-line style overrides.

    The result carries the `hydra` node, so `${hydra:...}` interpolations resolve; it is what
    the entry point would see, without running it. `check_types`: run the entry points'
    start-up type checks on it too (`check_config_types`; ValueError).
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
        if check_types:
            check_config_types(cfg)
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


# Lightning checks these itself (`devices` takes 1, "auto" or [0])
_LIGHTNING_KEYS = ("trainer", "logger", "callbacks")
GLOBAL_GROUPS = ("experiment", "hparams_search", "debug")  # `# @package _global_` groups


def _fits(value, default) -> bool:
    """Whether `value` keeps the type class of `default`: a null on either side takes anything;
    an integer where the default is a float is fine, not the reverse."""
    want, got = _kind(default), _kind(value)
    return (value is None or want is None or want == got
            or (want == "a number" and got == "an integer"))


def _type_error(key: str, value, default, origin: str) -> str:
    """The one-line complaint about a `value` that does not fit its key's `default`."""
    return f"{key} must be {_kind(default)}, got {value!r} (its default is {default!r}); {origin}"


def _parsed_overrides():
    """(parsed override, its text) of the running Hydra app's command line."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser

    task = list(HydraConfig.get().overrides.task)
    return list(zip(OverridesParser.create().parse_overrides(task), task, strict=True))


def _searchpath() -> list[str]:
    """The command line's `hydra.searchpath=[...]` (a user's own config folders), if any."""
    from hydra.core.hydra_config import HydraConfig

    return [t for t in HydraConfig.get().overrides.hydra if t.startswith("hydra.searchpath=")]


def _is_group(key: str) -> bool:
    return (CONF_DIR / key.split("@")[0]).is_dir()


def check_override_types(cfg: DictConfig) -> None:
    """At an entry point's start: ValueError naming the first command-line override whose value
    is of another type than its key's default (a number given text, a list given a number...).

    The defaults are the primary config composed with the same config-group choices and none of
    the value overrides; a null override and a null default take anything; keys under
    `trainer.`, `logger.` and `callbacks.` are Lightning's to check (`devices` takes 1, "auto"
    or a list). Inside a running Hydra app only."""
    import hydra
    from hydra.core.hydra_config import HydraConfig

    groups, values = [], []
    for o, text in _parsed_overrides():
        key = o.key_or_group
        if _is_group(key) and not o.is_delete():
            groups.append((key, text, o.is_add()))
        elif not (key.startswith(("hydra", *(f"{k}." for k in _LIGHTNING_KEYS)))
                  or o.is_delete()):
            values.append((key, text, o.is_add()))
    base = hydra.compose(HydraConfig.get().job.config_name,
                         overrides=_searchpath() + [text for _, text, _ in groups])
    for key, text, added in values:
        if added:
            continue
        try:
            default = OmegaConf.select(base, key)
            value = OmegaConf.select(cfg, key)
        except Exception:  # noqa: BLE001 - an interpolation that needs the run: not checked
            continue
        if not _fits(value, default):
            raise ValueError(_type_error(key, value, default, f"from the override {text!r}"))


def _mismatches(reference: DictConfig, cfg: DictConfig, prefix: str = ""):
    """(dotted key, value, default) of every leaf of `reference` whose value in `cfg` is of
    another type class; interpolations on either side, `hydra` and Lightning's keys are not
    compared."""
    for key in reference.keys():
        path = f"{prefix}{key}"
        if not prefix and key in ("hydra", *_LIGHTNING_KEYS):
            continue
        if key not in cfg or OmegaConf.is_interpolation(reference, key) \
                or OmegaConf.is_interpolation(cfg, key) or OmegaConf.is_missing(cfg, key):
            continue
        default, value = reference[key], cfg[key]
        if isinstance(default, DictConfig) and isinstance(value, DictConfig):
            yield from _mismatches(default, value, f"{path}.")
        elif not _fits(value, default):
            yield path, value, default


def check_config_file_types(cfg: DictConfig) -> None:
    """At an entry point's start: ValueError naming the first key that an experiment,
    hparams_search or debug file (the `_global_` groups) sets to another type than the key has
    without them (a number given text, a list given a number...).

    The reference is the primary config composed with the same choices of every other config
    group and none of the command line's values; a key the command line sets is checked there
    too, and named with its override. Inside a running Hydra app only."""
    import hydra
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    chosen = {g: o for g, o in hc.runtime.choices.items() if g in GLOBAL_GROUPS and o}
    if not chosen:
        return
    name = hc.job.config_name
    parsed = _parsed_overrides()
    groups = _searchpath() + [text for o, text in parsed if _is_group(o.key_or_group)
                              and o.key_or_group not in GLOBAL_GROUPS]
    for _ in range(len(hc.runtime.choices)):
        # the global files' group choices, one at a time, parents first (they bring children)
        reference = hydra.compose(name, overrides=groups, return_hydra_config=True)
        had = reference.hydra.runtime.choices
        todo = [g for g, o in hc.runtime.choices.items() if o is not None and had.get(g) != o
                and g not in GLOBAL_GROUPS and not g.startswith("hydra")]
        if not todo:
            break
        groups.append(f"{'' if todo[0] in had else '+'}{todo[0]}={hc.runtime.choices[todo[0]]}")
    origin = f"set by {', '.join(f'{g}={o}' for g, o in chosen.items())} ({name} config)"
    for key, value, default in _mismatches(reference, cfg):
        texts = [t for o, t in parsed
                 if key == o.key_or_group or key.startswith(f"{o.key_or_group}.")]
        where = f"from the override {texts[-1]!r}" if texts else origin
        raise ValueError(_type_error(key, value, default, where))


def check_config_types(cfg: DictConfig) -> None:
    """Both start-up type checks: the command line's values, then the `_global_` group files'."""
    check_override_types(cfg)
    check_config_file_types(cfg)
