"""eval=keep: the kept tree of a run is compared exactly as the run itself."""

from __future__ import annotations

import gzip
import json

import pytest
from tests.eval.test_compare import direction_runs, write_rows

from vitacman.config import compose
from vitacman.eval.compare import compare_runs
from vitacman.eval.keep import keep_run, run_eval


def add_study(run, seed, chosen):
    """A select_vitacman study of two trials in `run`, trial `chosen` the lower objective."""
    study = run / f"seed{seed}" / "select_vitacman"
    trials = []
    for trial, k in enumerate((64, 128)):
        value = 5.0 if trial == chosen else 7.0
        write_rows(study / str(trial), [(f"microwave_{i:04d}/v000/part1", "microwave", 100,
                                         "main", f"{value + i + seed:.4f}", "9.0")
                                        for i in range(3)])
        trials.append({"trial": trial, "params": {"eval.methods.vitacman.estimator.k": k},
                       "objective_deg": value + 1})
    (study / "study.json").write_text(json.dumps({"trials": trials, "best": None}))


def without_paths(result):
    return {k: v for k, v in result.items() if k not in ("baseline", "candidate")}


def test_a_kept_run_compares_as_the_run(tmp_path):
    base, cand, _ = direction_runs(tmp_path)
    for seed in (0, 1):
        add_study(base, seed, chosen=1)
        add_study(cand, seed, chosen=0)
    stages = ["direction", "select_vitacman"]
    files = keep_run(base, tmp_path / "kept_base", [0, 1], stages)
    keep_run(cand, tmp_path / "kept_cand", [0, 1], stages)
    assert [f.relative_to(tmp_path / "kept_base").as_posix() for f in files] == [
        "seed0/direction/per_sample.csv.gz", "seed0/select_vitacman/1/per_sample.csv.gz",
        "seed0/select_vitacman/study.json", "seed1/direction/per_sample.csv.gz",
        "seed1/select_vitacman/1/per_sample.csv.gz", "seed1/select_vitacman/study.json",
        "kept.json"]  # a study's study.json after its trial's file, kept.json last
    assert json.loads(files[-1].read_text())["files"] == [
        f.relative_to(tmp_path / "kept_base").as_posix() for f in files[:-1]]
    assert gzip.decompress(files[0].read_bytes()) == (base / "seed0" / "direction"
                                                      / "per_sample.csv").read_bytes()
    for stage in stages:
        on_runs, _ = compare_runs(base, cand, [0, 1], stage, ["vitacman"])
        kept, _ = compare_runs(tmp_path / "kept_base", cand, [0, 1], stage, ["vitacman"])
        both_kept, _ = compare_runs(tmp_path / "kept_base", tmp_path / "kept_cand", [0, 1],
                                    stage, ["vitacman"])
        assert without_paths(kept) == without_paths(on_runs) == without_paths(both_kept)
    again = keep_run(base, tmp_path / "again", [0, 1], stages)
    assert [f.read_bytes() for f in again] == [f.read_bytes() for f in files]
    kept_twice = keep_run(tmp_path / "kept_base", tmp_path / "twice", [0, 1], stages)
    assert [f.read_bytes() for f in kept_twice[:-1]] == [f.read_bytes() for f in files[:-1]]
    assert keep_run(base, tmp_path / "kept_base", [0, 1], stages) == files  # kept again


def test_eval_keep_refuses_bad_input(tmp_path):
    base, cand, _ = direction_runs(tmp_path)
    cfg = compose("eval", ["eval=keep", f"eval.run={base}", f"eval.dest={tmp_path / 'kept'}",
                           "eval.seeds=[0,1]", "eval.stages=[direction]"])
    assert run_eval(cfg, tmp_path / "out").startswith("eval=keep: 3 files")
    with pytest.raises(FileNotFoundError, match="neither per_sample.csv nor study.json"):
        keep_run(base, tmp_path / "k2", [0], ["select_vitacman"])
    with pytest.raises(ValueError, match="is the run itself"):
        keep_run(base, base, [0], ["direction"])
    with pytest.raises(ValueError, match="holds files but no kept.json"):
        keep_run(base, cand, [0], ["direction"])  # another run's folder is never written into
    with pytest.raises(ValueError, match="eval.dest is not set"):
        run_eval(compose("eval", ["eval=keep", f"eval.run={base}"]), tmp_path / "out")
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        run_eval(compose("eval", ["eval=keep", f"eval.run={tmp_path / 'nothing'}",
                                  f"eval.dest={tmp_path / 'k3'}"]), tmp_path / "out")
    both = tmp_path / "kept" / "seed0" / "direction"
    (both / "per_sample.csv").write_bytes(gzip.decompress(
        (both / "per_sample.csv.gz").read_bytes()))
    with pytest.raises(ValueError, match="both per_sample.csv and per_sample.csv.gz"):
        compare_runs(tmp_path / "kept", cand, [0], "direction", ["vitacman"])
