"""Methods of the direction benchmark from their configs (`conf/method/`): an estimator and
the flow it is fed (ground truth, none, or a trained network's prediction from a checkpoint
written by `vitacman-train`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from hydra.utils import instantiate

from vitacman.direction import DirectionEstimator
from vitacman.models.flow_predictor import network_flow

# flow(view, k) -> (N, 3) flow of part k for the view's points, or None for flow-free methods
FlowSource = Callable[[Mapping, int], np.ndarray | None]


class MethodUnavailable(RuntimeError):
    """A method that cannot run here (e.g. no trained checkpoint); reported, not fatal."""


@dataclass
class Method:
    """A benchmarked method: its name, its estimator and the flow it is fed (`flow_source`:
    "network", "ground_truth" or None)."""

    name: str
    estimator: DirectionEstimator
    flow: FlowSource
    flow_source: str | None = None


def ground_truth_flow(view: Mapping, k: int) -> np.ndarray:
    """The view's ground-truth flow of part k (the oracle's)."""
    return view["flows"][k - 1]


def no_flow(view: Mapping, k: int) -> None:
    """No flow (Normal-only)."""
    return None

# The paper's column order, a variant of Ours beside it, then the estimator's own upper bound.
ORDER = ("flowbot3d", "normal_only", "no_normal", "vitacman", "vitacman_signed",
         "vitacman_normal_signed", "oracle")


def build_method(name: str, cfg: Mapping) -> Method:
    """One method; MethodUnavailable when it needs a checkpoint it was not given."""
    source = cfg.get("flow_source")
    if source == "ground_truth":
        flow = ground_truth_flow
    elif source is None:
        flow = no_flow
    elif source == "network":
        if not cfg.get("checkpoint"):
            raise MethodUnavailable(
                f"no checkpoint: train its network with vitacman-train and pass "
                f"eval.methods.{name}.checkpoint=/path/to/last.ckpt")
        flow = network_flow(cfg["checkpoint"], cfg.get("model"), cfg.get("num_points"),
                            int(cfg.get("seed", 0)), bool(cfg.get("memoize", False)),
                            int(cfg.get("passes", 1)))
    else:
        raise ValueError(f"method {name}: flow_source must be network, ground_truth or null, "
                         f"got {source!r}")
    return Method(name, instantiate(cfg["estimator"]), flow, source)


def build_methods(methods: Mapping[str, Mapping]) -> tuple[list[Method], dict[str, str]]:
    """The runnable methods in the paper's order, and {name: reason} for the others; a method
    set to null (`eval.methods.oracle=null`) is left out."""
    methods = {name: cfg for name, cfg in methods.items() if cfg is not None}
    names = [n for n in ORDER if n in methods] + [n for n in methods if n not in ORDER]
    built, skipped = [], {}
    for name in names:
        try:
            built.append(build_method(name, methods[name]))
        except MethodUnavailable as err:
            skipped[name] = str(err)
    return built, skipped
