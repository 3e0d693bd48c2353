"""Fixtures of the asset tests: the real PartNet-Mobility object and generated objects."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from vitacman.assets.categories import CATEGORIES
from vitacman.config import compose

from .helpers import FIXTURE_ID, make_object, partnet_dir

OBJECTS_PER_CATEGORY = 3


@pytest.fixture(scope="session")
def fixture_folder() -> Path:
    folder = partnet_dir() / FIXTURE_ID
    if not (folder / "mobility.urdf").is_file():
        pytest.skip(f"PartNet-Mobility object {FIXTURE_ID} not found in {partnet_dir()}")
    return folder


@pytest.fixture(scope="session")
def generator_ranges() -> dict:
    """The generator's ranges as conf/assets.yaml composes them."""
    return OmegaConf.to_container(compose("assets").assets.generator, resolve=True)


@pytest.fixture(scope="session")
def generated(tmp_path_factory, generator_ranges) -> list:
    """[(ObjectSpec, folder)]: OBJECTS_PER_CATEGORY objects of every category."""
    root = tmp_path_factory.mktemp("generated")
    return [
        make_object(generator_ranges, c, i, root / f"{c}_{i:04d}")
        for c in CATEGORIES
        for i in range(OBJECTS_PER_CATEGORY)
    ]
