"""Fixtures of the eval tests."""

import pytest

from vitacman.eval import direction as ev


@pytest.fixture(scope="package")
def test_manifest(tmp_path_factory, renderer):
    """The manifest of a built dataset of two held-out objects: a door (revolute) and a table
    (drawers), at 200x150: handles are a few pixels, so the runs below take a visible handle
    from 1 pixel."""
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.data.builder import build_config, run_build

    tmp = tmp_path_factory.mktemp("eval")
    index = procedural_catalog(tmp / "assets", ["door", "table"]).index_json
    dataset, render = build_config(index, tmp / "ds", "dataset.n_shards=1",
                                   "dataset.views_per_object=3", "dataset.max_points=4096",
                                   "render.width=200", "render.height=150")
    manifest = run_build(dataset, render, 0, None, False)
    stored, skipped = manifest["counts"]["by_split"]["test"], manifest["skipped"]["total"]
    assert stored + skipped == 6 and stored >= 5  # a view may show no movable part
    return tmp / "ds" / "manifest.json"


@pytest.fixture(scope="package")
def test_split(test_manifest):
    """The held-out views of `test_manifest`."""
    return ev.open_split(test_manifest, "test")
