"""eval=compare: two runs' per-sample errors paired sample for sample, per seed and pooled."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy import stats

from vitacman.config import compose
from vitacman.eval.compare import compare_runs, run_eval

COLUMNS = ["sample_id", "category", "n_points", "set", "centroid:vitacman", "centroid:no_normal"]


def write_rows(folder, rows):
    """per_sample.csv of `rows`: (sample_id, category, n_points, set, vitacman, no_normal)."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "per_sample.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        writer.writerows(rows)


def errors(seed, n):
    rng = np.random.default_rng(seed)
    return rng.uniform(1, 30, n), rng.uniform(1, 30, n)


def direction_runs(tmp_path):
    """Two run folders of two seeds: the candidate 0.5-1.5 deg worse on Ours, the same on
    w/o normal; seed 1 has one sample only in the baseline, one on other points, one failure."""
    truth = {}
    for seed in (0, 1):
        ours, other = errors(seed, 12)
        ids = [f"{'door' if i % 3 else 'table'}_{i:04d}/v000/part1" for i in range(12)]
        base = [(k, k.split("_")[0], 500, "main", f"{a:.4f}", f"{b:.4f}")
                for k, a, b in zip(ids, ours, other, strict=True)]
        noise = np.random.default_rng(seed + 10).uniform(-0.5, 0.5, 12)
        cand = [(k, c, n, s, f"{float(a) + 1 + u:.4f}", b)
                for (k, c, n, s, a, b), u in zip(base, noise, strict=True)]
        base.append(("door_0099/v000/part1", "door", 300, "grazing_or_back_view", "80.0", "70.0"))
        if seed == 1:
            base.append(("door_0050/v000/part1", "door", 400, "main", "5.0", "5.0"))
            cand[0] = (*cand[0][:2], 499, *cand[0][3:])
            cand[1] = (*cand[1][:4], "failed: no unique mean", cand[1][5])
        write_rows(tmp_path / "base" / f"seed{seed}" / "direction", base)
        write_rows(tmp_path / "cand" / f"seed{seed}" / "direction", cand)
        truth[seed] = (base, cand)
    return tmp_path / "base", tmp_path / "cand", truth


def test_direction_runs_are_paired_sample_for_sample(tmp_path):
    base, cand, truth = direction_runs(tmp_path)
    result, pairs = compare_runs(base, cand, [0, 1], "direction", ["vitacman", "no_normal"])
    s0, s1 = result["seeds"]
    assert (s0["n"], s0["left_out"]) == (12, {})
    assert s1["n"] == 11 and s1["left_out"] == {"only in the baseline": 1,
                                                "other points (another view or object)": 1}
    x, y = pairs["vitacman"]
    expected_base, expected_cand = [], []
    for b, c in truth.values():  # the samples of both runs, sorted by id, seed by seed
        cand_rows = {r[0]: r for r in c}
        for r in sorted(b[:12]):
            if cand_rows[r[0]][2] == r[2]:
                expected_base.append(float(r[4]))
                cell = cand_rows[r[0]][4]
                expected_cand.append(90.0 if cell.startswith("failed") else float(cell))
    assert 90.0 in expected_cand  # seed 1's failure counts failure_deg
    np.testing.assert_allclose(x, expected_base)
    np.testing.assert_allclose(y, expected_cand)
    pooled = result["pooled"]["vitacman"]
    assert pooled["n"] == 23 and not pooled["not_above"]
    assert pooled["worse"]["p_t"] == pytest.approx(
        stats.ttest_rel(x, y, alternative="less").pvalue)
    assert pooled["better"]["p_t"] == pytest.approx(1 - pooled["worse"]["p_t"])
    doors = [float(r[4]) for r in truth[0][0][:12] if r[1] == "door"]
    assert s0["methods"]["vitacman"]["by_category"]["door"][0] == pytest.approx(np.mean(doors))
    same = result["pooled"]["no_normal"]
    assert same["not_above"] and same["worse"]["p_t"] == 1.0  # identical errors: no evidence


def test_categories_filter_and_nothing_shared(tmp_path):
    base, cand, _ = direction_runs(tmp_path)
    result, pairs = compare_runs(base, cand, [0], "direction", ["vitacman"], ["table"])
    assert result["seeds"][0]["n"] == 4 and set(
        result["seeds"][0]["methods"]["vitacman"]["by_category"]) == {"table"}
    with pytest.raises(ValueError, match="share no main-table sample"):
        compare_runs(base, cand, [0], "direction", ["vitacman"], ["oven"])
    with pytest.raises(ValueError, match="no column 'centroid:flowbot3d'"):
        compare_runs(base, cand, [0], "direction", ["flowbot3d"])
    with pytest.raises(FileNotFoundError, match="neither per_sample.csv nor study.json"):
        compare_runs(base, cand, [2], "direction", ["vitacman"])


def test_a_study_stage_is_read_at_its_chosen_trial(tmp_path):
    """select_<method>: the trial with the lowest objective, and its parameters reported."""
    for run, chosen in (("base", 1), ("cand", 0)):
        study = tmp_path / run / "seed0" / "select_vitacman"
        trials = []
        for trial, k in enumerate((64, 128)):
            value = 5.0 if trial == chosen else 7.0
            rows = [(f"microwave_{i:04d}/v000/part1", "microwave", 100, "main",
                     f"{value + i:.4f}", "9.0") for i in range(3)]
            write_rows(study / str(trial), rows)
            trials.append({"trial": trial, "params": {"eval.methods.vitacman.estimator.k": k},
                           "objective_deg": value + 1})
        (study / "study.json").write_text(json.dumps({"trials": trials, "best": None}))
    result, pairs = compare_runs(tmp_path / "base", tmp_path / "cand", [0], "select_vitacman",
                                 ["vitacman"])
    assert result["seeds"][0]["params"] == {"baseline": {"eval.methods.vitacman.estimator.k": 128},
                                            "candidate": {"eval.methods.vitacman.estimator.k": 64}}
    np.testing.assert_allclose(pairs["vitacman"], [[5, 6, 7], [5, 6, 7]])


def test_eval_compare_writes_its_outputs(tmp_path):
    base, cand, _ = direction_runs(tmp_path)
    cfg = compose("eval", ["eval=compare", f"eval.baseline={base}", f"eval.candidate={cand}",
                           "eval.seeds=[0,1]", "eval.methods=[vitacman,no_normal]"])
    text = run_eval(cfg, tmp_path / "out")
    assert (tmp_path / "out" / "compare.png").stat().st_size > 0
    saved = json.loads((tmp_path / "out" / "compare.json").read_text())
    assert saved["pooled"]["vitacman"]["n"] == 23
    assert "| vitacman | 23 |" in text and "2 other points" not in text
    assert "1 only in the baseline; 1 other points (another view or object)" in text
    bad = compose("eval", ["eval=compare", f"eval.baseline={tmp_path / 'missing'}",
                           f"eval.candidate={cand}"])
    with pytest.raises(FileNotFoundError, match="eval.baseline=.*not a run folder"):
        run_eval(bad, tmp_path / "out2")


def test_points_fingerprints_decide_the_pairing_where_both_runs_have_them(tmp_path):
    """Equal n_points on other points (a view subsampled otherwise) is not a pair when the
    runs record points_crc; runs without the column are matched on n_points."""
    columns = [*COLUMNS[:3], "points_crc", *COLUMNS[3:]]
    rows = {"base": [("door_0000/v000/part1", "door", 500, "aaaa0000", "main", "5.0", "6.0"),
                     ("door_0001/v000/part1", "door", 500, "bbbb0000", "main", "7.0", "8.0")],
            "cand": [("door_0000/v000/part1", "door", 500, "aaaa0000", "main", "4.0", "6.0"),
                     ("door_0001/v000/part1", "door", 500, "cccc0000", "main", "9.0", "8.0")]}
    for run, table in rows.items():
        folder = tmp_path / run / "seed0" / "direction"
        folder.mkdir(parents=True)
        with open(folder / "per_sample.csv", "w", newline="") as f:
            csv.writer(f).writerows([columns, *table])
    result, pairs = compare_runs(tmp_path / "base", tmp_path / "cand", [0], "direction",
                                 ["vitacman"])
    assert result["seeds"][0]["n"] == 1 and result["seeds"][0]["left_out"] == {
        "other points (another view or object)": 1}
    np.testing.assert_allclose(pairs["vitacman"][0], [5.0])
