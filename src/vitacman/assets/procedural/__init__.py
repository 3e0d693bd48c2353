"""The procedural generator: seeded objects of the paper's eight categories, PartNet format."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vitacman.assets.categories import CATEGORIES
from vitacman.assets.procedural.builder import ObjectBuilder, ObjectSpec
from vitacman.assets.procedural.categories import BODY_LABELS, BUILDERS
from vitacman.assets.procedural.parts import Parts
from vitacman.assets.procedural.sampler import Sampler

MATERIALS = ("body", "front", "handle", "dark", "metal")


def object_seed(seed: int, category: str, index: int) -> np.random.SeedSequence:
    """The seed of object `index` of `category`: independent of every other object's."""
    return np.random.SeedSequence([int(seed), CATEGORIES.index(category), int(index)])


def build_object(
    category: str, object_id: str, seed: np.random.SeedSequence, params: Mapping, common: Mapping
) -> ObjectSpec:
    """Sample one object of `category` from its ranges `params` and the shared ranges `common`."""
    if category not in BUILDERS:
        raise ValueError(f"unknown category {category!r}; the categories are {CATEGORIES}")
    sampler = Sampler(np.random.default_rng(seed))
    builder = ObjectBuilder(object_id, category, BODY_LABELS[category])
    colors = common["colors"]
    builder.colors = {m: sampler.color(colors[m], colors["jitter"]) for m in MATERIALS}
    BUILDERS[category](Parts(builder, sampler, common), params)
    return builder.finish()


__all__ = ["ObjectSpec", "build_object", "object_seed"]
