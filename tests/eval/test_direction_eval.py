"""The direction benchmark: statistics against scipy, known errors, failures, outputs."""

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy import stats

from vitacman.direction import (
    DirectionEstimate,
    DirectionEstimator,
    NormalOnlyEstimator,
    OracleEstimator,
)
from vitacman.eval import direction as ev
from vitacman.eval.methods import Method, build_methods, ground_truth_flow, no_flow
from vitacman.eval.protocol import MAIN, Protocol
from vitacman.eval.stats import paired_test, stars, summarize
from vitacman.geometry import axis_angle_to_matrix


def test_statistics_equal_scipy_and_hand_computation():
    ours = np.array([3.0, 5.5, 2.0, 8.0, 4.5, 6.0, 1.0, 7.5])
    base = np.array([4.0, 7.0, 2.5, 9.5, 4.0, 8.5, 3.0, 9.0])
    p = paired_test(ours, base)
    d = ours - base
    t = d.mean() / (d.std(ddof=1) / np.sqrt(len(d)))
    assert p["t"] == pytest.approx(t)
    assert p["p_t"] == pytest.approx(stats.t.cdf(t, len(d) - 1))
    assert p["p_wilcoxon"] == pytest.approx(stats.wilcoxon(ours, base, alternative="less").pvalue)
    half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d))
    assert (p["ci_low_deg"], p["ci_high_deg"]) == pytest.approx((d.mean() - half, d.mean() + half))
    s = summarize(ours)
    assert s["mean_deg"] == pytest.approx(ours.mean())
    assert s["std_deg"] == pytest.approx(ours.std(ddof=1))
    assert s["median_deg"] == pytest.approx(np.median(ours)) and s["under_10_deg"] == 1.0
    assert [stars(x) for x in (1e-5, 5e-4, 5e-3, 0.03, 0.2)] == ["****", "***", "**", "*", "ns"]
    same = paired_test(ours, ours.copy())  # a variant equal to ours everywhere
    assert same["p_t"] == same["p_wilcoxon"] == 1.0 and same["mean_diff_deg"] == 0.0


LOW_RES = Protocol(min_handle_pixels=1)


class Rotated(DirectionEstimator):
    """Wraps an estimator and turns its direction by a fixed angle about a perpendicular axis."""

    name, flow_source = "rotated", "ground_truth"

    def __init__(self, inner, angle_deg):
        self.inner, self.angle = inner, np.radians(angle_deg)

    def estimate(self, points, normals, movable_mask, flow, grasp_point):
        d, info = self.inner.estimate(points, normals, movable_mask, flow, grasp_point)
        axis = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
        return DirectionEstimate(axis_angle_to_matrix(axis, self.angle) @ d, info)


class AlwaysFails(DirectionEstimator):
    name, flow_source = "fails", None

    def estimate(self, points, normals, movable_mask, flow, grasp_point):
        return DirectionEstimate(np.zeros(3), {"valid": False, "reason": "deliberate"})


def test_oracle_known_rotation_and_failures(test_split, tmp_path):
    methods = [Method("oracle", OracleEstimator(), ground_truth_flow),
               Method("rotated", Rotated(OracleEstimator(), 25.0), ground_truth_flow),
               Method("normal_only", NormalOnlyEstimator(), no_flow),
               Method("fails", AlwaysFails(), no_flow)]
    records, seconds = ev.run_methods(test_split, methods, LOW_RES, progress=False)
    assert records and set(seconds) == {m.name for m in methods}
    names = [m.name for m in methods]
    results = ev.analyse(records, names, reference="oracle", protocol=LOW_RES)
    everything = results["stress_sets"]["all_samples"]["grasps"]["centroid"]["methods"]
    # the ground-truth flow is the chord of a 0.02 rad opening: half of it from the tangent
    assert everything["oracle"]["n"] == len(records)
    assert everything["oracle"]["mean_deg"] < np.degrees(0.02) / 2 + 0.05
    oracle = np.array([r["errors"][("centroid", "oracle")] for r in records])
    rotated = np.array([r["errors"][("centroid", "rotated")] for r in records])
    assert np.all(np.abs(rotated - 25.0) <= oracle + 1e-6)  # the triangle inequality's band
    assert everything["fails"]["failures"] == len(records) and everything["fails"]["n"] == 0
    assert everything["fails"]["failure_reasons"] == {"deliberate": len(records)}
    main = [r for r in records if r["set"] == MAIN]
    assert len(main) >= 3 and results["samples"][MAIN] == len(main)  # the table's drawer fronts
    centroid = results["grasps"]["centroid"]["methods"]
    assert centroid["oracle"]["n"] == len(main) and centroid["fails"]["failures"] == len(main)
    pair = results["grasps"]["centroid"]["pairs"]["oracle_vs_rotated"]
    assert pair["n"] == len(main) and pair["p_t"] < 1e-3

    paths = ev.write_outputs(tmp_path, records, results, names, {"flowbot3d": "no checkpoint"})
    table = paths["table"].read_text()
    assert "**" in table and "failed " + str(len(records)) in table and "no checkpoint" in table
    image = mpimg.imread(paths["violin_centroid"])
    assert image.shape[0] > 100 and image.std() > 0.01
    rows = paths["per_sample"].read_text().splitlines()
    assert len(rows) == len(records) + 1 and "failed: deliberate" in rows[1]
    assert (tmp_path / "error_vs_view_angle.png").stat().st_size > 5000


def test_local_fits_at_several_k_share_one_neighbour_search_per_part(test_split, monkeypatch):
    """Two local-fit methods of one run (k = 16 and 48) search each part's neighbours once,
    at the larger k; each scores exactly what it scores alone."""
    both = [Method("oracle", OracleEstimator(k=16), ground_truth_flow),
            Method("oracle_wide", OracleEstimator(k=48), ground_truth_flow)]
    alone = {m.name: ev.run_methods(test_split, [m], LOW_RES, progress=False)[0] for m in both}
    searches = []
    original = ev.knn_indices
    monkeypatch.setattr(ev, "knn_indices", lambda p, k: searches.append(k) or original(p, k))
    records, _ = ev.run_methods(test_split, both, LOW_RES, progress=False)
    assert searches and set(searches) <= {48} | {r["n_points"] for r in records}
    assert len(searches) <= len(records)
    for m in both:
        assert [r["errors"] for r in alone[m.name]] == [
            {key: e for key, e in r["errors"].items() if key[1] == m.name} for r in records]


def test_methods_from_config_and_the_cli(test_split, tmp_path):
    import subprocess
    import sys

    from vitacman.config import compose

    cfg = compose("eval")
    methods, skipped = build_methods(OmegaConf.to_container(cfg.eval.methods, resolve=True))
    assert [m.name for m in methods] == ["normal_only", "oracle"]
    assert set(skipped) == {"flowbot3d", "no_normal", "vitacman"}
    manifest = Path(test_split.shards[0]).parent.parent / "manifest.json"
    done = subprocess.run([str(Path(sys.executable).parent / "vitacman-eval"),
                           f"eval.dataset={manifest}", "eval.reference=oracle",
                           f"paths.output_dir={tmp_path}", "eval.progress=false",
                           "eval.protocol.min_handle_pixels=1", "logger=csv"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    (run,) = (tmp_path / "eval" / "runs").iterdir()
    for name in ("results.json", "per_sample.csv", "table.md", "violin.png", "violin_handle.png",
                 "error_vs_view_angle.png"):
        assert (run / name).exists(), name
    assert list(run.rglob("metrics.csv"))
    missing = subprocess.run([str(Path(sys.executable).parent / "vitacman-eval"),
                              f"eval.dataset={tmp_path / 'nope.json'}",
                              f"paths.output_dir={tmp_path}"], capture_output=True, text=True)
    assert missing.returncode == 1 and "vitacman-build" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_a_run_in_shards_merges_into_the_same_table_as_one_process(test_split, tmp_path):
    """-m eval.num_shards=2 'eval.shard=range(2)' (joblib: side by side): each shard a
    contiguous block of the views; merged at the multirun's end into the outputs of one
    unsharded run, sample for sample. A missing shard stops the merge with a clear error."""
    import json
    import shutil
    import subprocess
    import sys

    manifest = Path(test_split.shards[0]).parent.parent / "manifest.json"
    common = [f"eval.dataset={manifest}", "eval.reference=oracle", "eval.progress=false",
              "eval.protocol.min_handle_pixels=1", "eval.methods.oracle.estimator.k=24"]
    cli = str(Path(sys.executable).parent / "vitacman-eval")
    whole = subprocess.run([cli, *common, f"hydra.run.dir={tmp_path / 'whole'}"],
                           capture_output=True, text=True, timeout=300)
    assert whole.returncode == 0, whole.stderr[-2000:]
    sweep = tmp_path / "sharded"
    sharded = subprocess.run([cli, "-m", *common, "eval.num_shards=2", "eval.shard=range(2)",
                              "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                              f"hydra.sweep.dir={sweep}"],
                             capture_output=True, text=True, timeout=300)
    assert sharded.returncode == 0, sharded.stderr[-2000:]
    parts = [json.loads((sweep / str(i) / "results.json").read_text())["parts"] for i in (0, 1)]
    assert all(parts) and sum(parts) == json.loads((sweep / "results.json").read_text())["parts"]
    assert (sweep / "per_sample.csv").read_text() == (tmp_path / "whole" / "per_sample.csv"
                                                      ).read_text()
    merged, one = (json.loads(p.read_text()) for p in (sweep / "results.json",
                                                         tmp_path / "whole" / "results.json"))
    assert merged["grasps"] == one["grasps"] and merged["stress_sets"] == one["stress_sets"]
    assert merged["num_shards"] == 2 and one["num_shards"] == 1
    assert (sweep / "table.md").read_text() == (tmp_path / "whole" / "table.md").read_text()
    shutil.rmtree(sweep / "1")
    with pytest.raises(ValueError, match=r"got shards \[0\] of 2"):
        ev.merge_shards([sweep / "0"], tmp_path / "again")
    with pytest.raises(ValueError, match="eval.shard=2 must be in"):
        ev.shard_views(10, 2, 2)


def test_seed_multirun_is_aggregated(test_split, tmp_path):
    import json
    import subprocess
    import sys

    manifest = Path(test_split.shards[0]).parent.parent / "manifest.json"
    done = subprocess.run([str(Path(sys.executable).parent / "vitacman-eval"), "-m",
                           "seed=0,1", f"eval.dataset={manifest}", "eval.reference=oracle",
                           "eval.protocol.min_handle_pixels=1",
                           f"paths.output_dir={tmp_path}", "eval.progress=false",
                           "eval.methods.oracle.estimator.max_samples=200"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    (sweep,) = (tmp_path / "eval" / "multirun").iterdir()
    agg = json.loads((sweep / "aggregate.json").read_text())
    oracle = agg["centroid"]["oracle"]
    runs = [json.loads((sweep / str(i) / "results.json").read_text()) for i in (0, 1)]
    means = [r["grasps"]["centroid"]["methods"]["oracle"]["mean_deg"] for r in runs]
    assert oracle["runs"] == 2 and oracle["mean_of_means"] == pytest.approx(np.mean(means))
    assert "oracle" in (sweep / "aggregate.md").read_text()
    # paired tests over both runs' samples: as many pairs as the two runs' own tests together
    pooled = agg["pooled_pairs"]["oracle_vs_normal_only"]
    per_run = [r["grasps"]["centroid"]["pairs"]["oracle_vs_normal_only"]["n"] for r in runs]
    assert pooled["n"] == sum(per_run) > 0 and pooled["p_t"] is not None
    assert "| oracle_vs_normal_only |" in (sweep / "aggregate.md").read_text()
    # vitacman-demo's jobs also hold <job>/direction_extra/: its own aggregate, stress sets too
    import shutil

    from omegaconf import OmegaConf

    from vitacman.eval.aggregate import AggregateSeeds

    for i in (0, 1):
        (sweep / str(i) / "direction_extra").mkdir()
        for name in ("results.json", "per_sample.csv"):
            shutil.copyfile(sweep / str(i) / name, sweep / str(i) / "direction_extra" / name)
    AggregateSeeds().on_multirun_end(OmegaConf.create(
        {"hydra": {"sweep": {"dir": str(sweep)}, "sweeper": {"_target_": "basic"}}}))
    extra = json.loads((sweep / "aggregate_direction_extra.json").read_text())
    assert extra["main"]["centroid"]["oracle"] == oracle
    assert extra["main"]["pooled_pairs"]["oracle_vs_normal_only"]["n"] == pooled["n"]
    for name, table in extra["stress_sets"].items():
        stress = [r["stress_sets"][name]["grasps"]["centroid"]["methods"]["oracle"] for r in runs]
        scored = [m["mean_deg"] for m in stress if m.get("n")]
        assert table["centroid"]["oracle"]["mean_of_means"] == pytest.approx(np.mean(scored))
    assert extra["stress_sets"], "the test split has views outside the main table"
    assert "## Stress set" in (sweep / "aggregate_direction_extra.md").read_text()


def test_trained_checkpoints_plug_into_their_methods(test_split, tmp_path):
    """A flow net checkpoint (here an untrained tiny one, exported in the released format) runs
    as the `vitacman` method on every part, its flow and its estimate diagnosed; a checkpoint
    of another model is refused."""
    from tests.models.conftest import save_flownet

    from vitacman.config import compose

    tiny = {"in_features": ["mask", "normals"], "head": [16], "dropout": 0.0,
            "sa": [{"npoint_ratio": 4, "radii": [0.05, 0.1], "nsamples": [8, 8],
                    "mlps": [[8], [8]]}] * 4, "fp": [[16], [16], [16], [16]]}
    ckpt = tmp_path / "model.pt"
    save_flownet(ckpt, tiny)  # its output layer drawn: a flow on every point
    cfg = OmegaConf.to_container(compose("eval", [f"eval.methods.vitacman.checkpoint={ckpt}",
                                                  "eval.methods.vitacman.num_points=1024"])
                                 .eval.methods, resolve=True)
    methods, skipped = build_methods(cfg)
    assert "vitacman" in [m.name for m in methods] and "vitacman" not in skipped
    vitacman = next(m for m in methods if m.name == "vitacman")
    records, _ = ev.run_methods(test_split, [vitacman], LOW_RES, progress=False,
                                diagnose_flow=True)
    outcomes = [("centroid", "vitacman") in r["errors"] or ("centroid", "vitacman") in r["failures"]
                for r in records]
    assert records and all(outcomes)  # an error or a counted failure on every part
    assert all(set(r["flow"]) == {"vitacman"} and "nonrigid" in r["flow"]["vitacman"]
               for r in records)  # the learned flow diagnosed on every part
    scored = [r["flow"]["vitacman"] for r in records if ("centroid", "vitacman") in r["errors"]]
    assert scored and all(0 <= s["opposite_share"] <= 1 and s["kappa"] >= 0 for s in scored)
    cfg["flowbot3d"]["checkpoint"] = str(ckpt)  # holds a flownet, not a flowbot3d
    with pytest.raises(ValueError, match="flowbot3d"):
        build_methods(cfg)


def test_a_checkpoint_list_on_the_command_line_is_an_ensemble_method(tmp_path):
    """eval.methods.vitacman.checkpoint=[a,b] (what demo.train.nets > 1 passes) builds one
    method whose flow is the mean of the two nets' flows."""
    from tests.models.conftest import save_flownet

    from vitacman.config import compose
    from vitacman.models.flow_predictor import network_flow

    ckpts = [tmp_path / "a.pt", tmp_path / "b.pt"]
    for seed, ckpt in enumerate(ckpts):
        save_flownet(ckpt, seed=seed)
    cfg = OmegaConf.to_container(
        compose("eval", [f"eval.methods.vitacman.checkpoint=[{ckpts[0]},{ckpts[1]}]",
                         "eval.methods.vitacman.num_points=256"]).eval.methods, resolve=True)
    methods, _ = build_methods(cfg)
    vitacman = next(m for m in methods if m.name == "vitacman")
    gen = np.random.default_rng(0)
    view = {"points": gen.random((300, 3), dtype=np.float32),
            "normals": gen.standard_normal((300, 3)).astype(np.float32),
            "movable": (gen.random(300) < 0.5).astype(np.int64)}
    a, b = (network_flow(c, "flownet", 256, seed=cfg["vitacman"]["seed"])(view, 1)
            for c in ckpts)
    assert np.abs(a - b).max() > 1e-3
    np.testing.assert_allclose(vitacman.flow(view, 1), (a + b) / 2, rtol=1e-6, atol=1e-7)



def test_views_cut_to_max_points_and_main_only_runs(test_split):
    """`eval.max_points` cuts every view to a seeded subset, the same for every method and
    run; `eval.only_main` scores the main table's samples only, exactly as a full run does."""
    view = test_split[0]
    cut = ev.subsample_view(view, 500, seed=3)
    assert len(cut["points"]) == len(cut["movable"]) == cut["flows"].shape[1] == 500
    keep = np.flatnonzero(np.isin(view["points"][:, 0], cut["points"][:, 0]))
    np.testing.assert_array_equal(cut["flows"], view["flows"][:, keep])
    np.testing.assert_array_equal(ev.subsample_view(view, 500, seed=3)["points"], cut["points"])
    assert ev.subsample_view(view, 10**6, seed=3) is view
    # the scored subsample is seeded by the view's id, not its place in the split: a view is
    # scored on the same points in any dataset that holds it (eval=compare pairs on that)
    first, k, _ = next(ev.part_items(test_split, Protocol(), 500, seed=3))
    own = ev.subsample_view(view, 500, ev.view_seed(3, view["sample_id"]))
    np.testing.assert_array_equal(first["points"], own["points"])
    oracle = Method("oracle", OracleEstimator(max_samples=200), ground_truth_flow, "ground_truth")
    strict = Protocol(min_handle_pixels=1, max_view_angle_deg=30.0)  # some views excluded
    full, _ = ev.run_methods(test_split, [oracle], strict, progress=False, max_points=1500)
    main, _ = ev.run_methods(test_split, [oracle], strict, progress=False, max_points=1500,
                             only_main=True)
    assert [r["set"] for r in full] == [r["set"] for r in main]
    assert any(r["set"] == MAIN for r in full) and any(r["set"] != MAIN for r in full)
    for a, b in zip(full, main, strict=True):
        assert a["n_points"] <= 1500
        if a["set"] == MAIN:
            assert a["errors"] == b["errors"] and a["failures"] == b["failures"]
        else:
            assert not b["errors"] and not b["failures"]


def test_a_flow_that_raises_is_a_counted_failure_not_a_crash(test_split):
    def broken(view, k):
        raise ValueError("the net refused this view")

    methods = [Method("broken", OracleEstimator(max_samples=50), broken, "network")]
    records, _ = ev.run_methods(test_split, methods, LOW_RES, progress=False, max_points=800,
                                diagnose_flow=True)
    reasons = {r["failures"].get(("centroid", "broken")) for r in records}
    assert reasons == {"bad input: the net refused this view"}
    assert not any(r["flow"] for r in records)


def test_eval_categories_keeps_only_those_categories_with_a_clear_error_when_none(
        test_manifest):
    tables = ev.open_split(test_manifest, "test", categories=["table"])
    assert len(tables) and {e["category"] for e in tables.entries} == {"table"}
    assert len(ev.open_split(test_manifest, "test")) > len(tables)  # the door's views too
    with pytest.raises(ValueError, match=r"no 'test' views of categories \['box'\]"):
        ev.open_split(test_manifest, "test", categories=["box"])
