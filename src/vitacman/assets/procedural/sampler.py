"""Draws from the generator's config ranges with one seeded numpy Generator.

Config conventions: `[low, high]` floats are uniform ranges; `[low, high]` ints are inclusive
integer ranges; a mapping of names to weights is a categorical choice; a float in [0, 1] under
a `*_probability` key is a Bernoulli probability.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


class Sampler:
    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def uniform(self, bounds: Sequence[float]) -> float:
        low, high = bounds
        if low > high:
            raise ValueError(f"range [{low}, {high}] is empty")
        return float(self.rng.uniform(low, high))

    def integer(self, bounds: Sequence[int]) -> int:
        low, high = (int(b) for b in bounds)
        if low > high:
            raise ValueError(f"range [{low}, {high}] is empty")
        return int(self.rng.integers(low, high + 1))

    def choice(self, weights: Mapping[str, float]) -> str:
        names = list(weights)
        p = np.array([float(weights[n]) for n in names])
        if p.min() < 0 or p.sum() <= 0:
            raise ValueError(
                f"choice weights must be >= 0 with a positive sum, got {dict(weights)}"
            )
        return names[int(self.rng.choice(len(names), p=p / p.sum()))]

    def chance(self, probability: float) -> bool:
        return bool(self.rng.random() < probability)

    def color(
        self, palette: Sequence[Sequence[float]], jitter: float
    ) -> tuple[float, float, float]:
        """One palette entry, each channel moved by up to +-jitter, clipped to [0, 1]."""
        base = np.asarray(palette[int(self.rng.integers(len(palette)))], float)
        rgb = np.clip(base + self.rng.uniform(-jitter, jitter, 3), 0.0, 1.0)
        return tuple(float(round(c, 4)) for c in rgb)
