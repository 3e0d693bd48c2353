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
                           "eval.progress=false", "eval.gif.every=40", "eval.gif.width=320",
                           "eval.gif.height=240",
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
    assert gif.size == (320 + 120, 240)  # the scene and, beside it, the two pads
    arrows = 0
    for i in range(gif.n_frames):  # red displacement arrows on the pads' column
        gif.seek(i)
        pads = np.asarray(gif.convert("RGB"))[:, 320:].astype(int)
        arrows += int(((pads[..., 0] > 180) & (pads[..., 1] < 90) & (pads[..., 2] < 90)).sum())
    assert arrows > 0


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


def test_parts_are_taken_fronts_first_round_robin_over_category_and_joint_kind(tmp_path):
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.eval.protocol import FRONTS
    from vitacman.eval.rollout import joint_kind, select_parts

    index = procedural_catalog(tmp_path / "assets", ["door", "oven", "table"], 3).index_json
    everything = select_parts(index, "test", 0, 1, None, FRONTS)
    fronts = [(m, k) for m, k in everything if m.part(k).semantic in FRONTS]
    assert 0 < len(fronts) < len(everything)  # the doors' levers are not fronts
    strata = {(m.category, joint_kind(m.part(k))) for m, k in fronts}
    first = select_parts(index, "test", 0, 1, len(strata), FRONTS)  # one front per stratum
    assert {(m.category, joint_kind(m.part(k))) for m, k in first} == strata
    assert all(m.part(k).semantic in FRONTS for m, k in first)
    assert len(select_parts(index, None, 0, 1, None)) >= len(everything)  # split null: all
    # fronts only, of the categories asked
    assert sorted((m.object_id, k) for m, k in select_parts(index, "test", 0, 1, None, FRONTS,
                                                            fronts_only=True)) == \
        sorted((m.object_id, k) for m, k in fronts)
    ovens = select_parts(index, "test", 0, 1, None, FRONTS, ["oven"])
    assert ovens and {m.category for m, _ in ovens} == {"oven"}
    with pytest.raises(ValueError, match=r"eval.categories: \['box'\] have no 'test' objects"):
        select_parts(index, "test", 0, 1, None, FRONTS, ["box"])


def test_a_rerun_resumes_every_part_and_merged_shards_equal_one_run(renderer, tmp_path):
    """Two shards merged give the records of one run; a rerun in a finished folder rolls
    nothing out again; a run killed after some parts redoes only the missing ones."""
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.config import compose
    from vitacman.eval.rollout import merge_runs, run_eval

    index = procedural_catalog(tmp_path / "assets", ["table"], 2).index_json
    base = ["eval=rollout", f"eval.assets_index={index}", "eval.max_parts=2",
            "eval.oracle_rotated_deg=[0]", "eval.controllers=[open_loop]", "eval.progress=false",
            "eval.gif.enabled=false", "eval.control.max_steps=60", "eval.methods.flowbot3d=null",
            "eval.methods.no_normal=null", "eval.methods.vitacman=null",
            "eval.methods.oracle=null", "eval.methods.normal_only=null"]

    def rows(folder):
        return sorted(csv.DictReader((folder / "per_rollout.csv").open()),
                      key=lambda r: (r["object_id"], r["part"]))

    whole = tmp_path / "whole"
    run_eval(compose("eval", base), whole)
    for i in range(2):
        run_eval(compose("eval", [*base, f"eval.shard={i}", "eval.num_shards=2"]),
                 tmp_path / f"shard{i}")
    merge_runs([tmp_path / "shard0", tmp_path / "shard1"], tmp_path / "merged")
    drop = ("wall_time",)
    strip = [{k: v for k, v in r.items() if k not in drop} for r in rows(whole)]
    assert len(strip) == 2
    assert [{k: v for k, v in r.items() if k not in drop} for r in rows(tmp_path / "merged")] \
        == strip
    merged = json.loads((tmp_path / "merged" / "results.json").read_text())
    assert merged["parts"] == 2 and merged["num_shards"] == 2
    summary = run_eval(compose("eval", base), whole)  # nothing left to do
    assert "2 parts (2 resumed)" in summary
    first = sorted((whole / "parts").glob("*.json"))[0]
    first.unlink()  # as if killed before this part finished
    summary = run_eval(compose("eval", base), whole)
    assert "2 parts (1 resumed)" in summary and first.is_file()
    assert [{k: v for k, v in r.items() if k not in drop} for r in rows(whole)] == strip
