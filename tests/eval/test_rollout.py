"""vitacman-eval eval=rollout on one generated drawer: outputs agree with each other and with
an independent recount; Wilson intervals against scipy."""

import csv
import json

import numpy as np
import pytest
from scipy.stats import binomtest

from vitacman.eval.stats import wilson_interval


@pytest.mark.parametrize("k, n", [(0, 5), (3, 10), (7, 10), (10, 10), (41, 97)])
def test_wilson_interval_matches_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    np.testing.assert_allclose(wilson_interval(k, n), (ci.low, ci.high), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 15.0, 45.0, 90.0])
def test_a_rotated_direction_is_rotated_by_the_angle_asked(angle):
    from vitacman.eval.rollout import rotated

    rng = np.random.default_rng(3)
    for d in rng.normal(size=(20, 3)):
        d /= np.linalg.norm(d)
        r = rotated(d, angle, rng)
        assert np.linalg.norm(r) == pytest.approx(1.0, abs=1e-12)
        between = np.degrees(np.arctan2(np.linalg.norm(np.cross(d, r)), r @ d))
        assert between == pytest.approx(angle, abs=1e-9)


def test_rollout_eval_writes_consistent_outputs(renderer, tmp_path):
    from PIL import Image

    from vitacman.assets.catalog import procedural_catalog
    from vitacman.config import compose
    from vitacman.eval.rollout import run_eval

    index = procedural_catalog(tmp_path / "assets", ["table"]).index_json
    cfg = compose("eval", ["eval=rollout", f"eval.assets_index={index}", "eval.max_parts=1",
                           "eval.oracle_rotated_deg=[30]", "eval.controllers=[tacman,open_loop]",
                           "eval.progress=false", "eval.gif.every=40",
                           "eval.control.controllers.tacman.step=5e-4",
                           "eval.control.controllers.open_loop.step=5e-4"])
    out = tmp_path / "out"
    summary = run_eval(cfg, out)
    results = json.loads((out / "results.json").read_text())
    rows = list(csv.DictReader((out / "per_rollout.csv").open()))
    methods = ["normal_only", "oracle", "oracle_rotated_30"]  # the network methods: no checkpoint
    assert sorted(results["skipped_methods"]) == ["flowbot3d", "no_normal", "vitacman"]
    assert len(rows) == results["rollouts"] == 2 * len(methods)
    for m in methods:
        for c in ("tacman", "open_loop"):
            mine = [r for r in rows if r["method"] == m and r["controller"] == c]
            cell = results["table"][f"{m}/{c}"]
            assert cell["n"] == len(mine) == 1
            assert cell["successes"] == sum(r["success"] == "True" for r in mine)
            assert f"{cell['successes']}/{cell['n']}" in (out / "table.md").read_text()
    by = {(r["method"], r["controller"]): r for r in rows}
    assert float(by["oracle_rotated_30", "tacman"]["initial_error_deg"]) == pytest.approx(30, abs=1)
    assert by["oracle_rotated_30", "tacman"]["success"] == "True"
    assert by["oracle_rotated_30", "open_loop"]["reason"].startswith("slip")
    # the success-vs-error curve recounts the per-rollout rows
    curve = results["success_vs_error"]["curves"]["tacman"]
    errors = [float(r["initial_error_deg"]) for r in rows if r["controller"] == "tacman"]
    assert sum(curve["n"]) == len(errors)
    assert (out / "success_vs_error.png").stat().st_size > 1000
    gif = Image.open(out / "rollout.gif")
    assert gif.n_frames > 1 and "rollout.gif" in summary


def test_shards_partition_the_objects(tmp_path):
    """`eval.shard=i eval.num_shards=n` jobs of a multirun cover every part exactly once."""
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.eval.rollout import select_parts

    index = procedural_catalog(tmp_path / "assets", ["door", "table"], 3).index_json
    everything = {(m.object_id, k) for m, k in select_parts(index, "test", 0, 1, None)}
    shards = [{(m.object_id, k) for m, k in select_parts(index, "test", i, 3, None)}
              for i in range(3)]
    assert set().union(*shards) == everything and sum(map(len, shards)) == len(everything)
    assert {o for o, _ in everything} == {f"{c}_{i:04d}" for c in ("door", "table")
                                          for i in range(3)}
    assert len(select_parts(index, "test", 0, 1, 2)) == 2
    with pytest.raises(ValueError, match="eval.shard=3"):
        select_parts(index, "test", 3, 3, None)
    with pytest.raises(ValueError, match="no 'train' objects"):
        select_parts(index, "train", 0, 1, None)
