"""Shared test fixtures: seeded generators and the real PartNet-Mobility fixture location."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def partnet_dir():
    """The real PartNet-Mobility object 45780 (storage furniture, two doors, two handles), or
    a clean skip where the shared folder is absent."""
    import os
    from pathlib import Path

    from vitacman.config import ROOT_DIR

    root = Path(os.environ.get("VITACMAN_PARTNET_DIR",
                               ROOT_DIR.parent / "shared" / "assets" / "partnet_mobility"))
    folder = root / "45780"
    if not (folder / "mobility.urdf").exists():
        pytest.skip(f"PartNet-Mobility fixture not found at {folder} (set VITACMAN_PARTNET_DIR)")
    return folder


@pytest.fixture(scope="session")
def renderer():
    """Skip cleanly when SAPIEN has no rendering device (no GPU and no software driver)."""
    sim = pytest.importorskip("vitacman.sim")
    try:
        sim.check_rendering()
    except sim.RenderingUnavailable as err:
        pytest.skip(str(err))
    return sim
