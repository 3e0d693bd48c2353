"""Hyperparameters chosen on validation: the study's objective, a real Optuna study through
the CLI, and the checks on what a later run takes from it."""

import shutil
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from vitacman.eval.selection import objective_deg, selected_params


def test_objective_counts_failures_at_the_failure_angle():
    results = {"grasps": {"centroid": {"methods": {
        "vitacman": {"n": 3, "mean_deg": 10.0, "failures": 1},
        "empty": {"n": 0, "failures": 0}}}}}
    assert objective_deg(results, "vitacman", failure_deg=90.0) == pytest.approx(30.0)
    assert objective_deg(results, "vitacman", failure_deg=50.0) == pytest.approx(20.0)
    with pytest.raises(ValueError, match="no sample"):
        objective_deg(results, "empty")
    with pytest.raises(ValueError, match="not a method of this run"):
        objective_deg(results, "flowbot3d")


def test_a_study_chooses_on_its_split_and_test_studies_are_refused(test_split, tmp_path):
    """An Optuna grid study (hparams_search=direction_estimator) over the estimator's k, here
    with the ground-truth flow and on the fixture's test split: every trial is scored, the
    winner is the trial of lowest objective, study.md lists them; a run asked to take the
    winner refuses it because it was not chosen on val."""
    import json
    import subprocess
    import sys

    manifest = Path(test_split.shards[0]).parent.parent / "manifest.json"
    sweep = tmp_path / "study"
    eval_cli = str(Path(sys.executable).parent / "vitacman-eval")
    done = subprocess.run([eval_cli, "-m", "hparams_search=direction_estimator",
                           "eval.split=test", f"eval.dataset={manifest}",
                           "eval.methods.vitacman.flow_source=ground_truth",
                           "eval.methods.vitacman.estimator.k=choice(4,64)",
                           "eval.protocol.min_handle_pixels=1", "eval.progress=false",
                           f"hydra.sweep.dir={sweep}"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = json.loads((sweep / "study.json").read_text())["trials"]
    assert sorted(r["params"]["eval.methods.vitacman.estimator.k"] for r in rows) == ["4", "64"]
    best = OmegaConf.load(sweep / "optimization_results.yaml")
    winner = min(rows, key=lambda r: r["objective_deg"])
    assert best.best_value == pytest.approx(winner["objective_deg"])
    assert str(best.best_params["eval.methods.vitacman.estimator.k"]) == \
        winner["params"]["eval.methods.vitacman.estimator.k"]
    assert "| vitacman.estimator.k=" in (sweep / "study.md").read_text()
    with pytest.raises(ValueError, match="chosen on the 'test' split"):
        selected_params([sweep / "optimization_results.yaml"])
    refused = subprocess.run([eval_cli, f"eval.dataset={manifest}", "eval.progress=false",
                              f"eval.hparams_from=[{sweep / 'optimization_results.yaml'}]",
                              f"hydra.run.dir={tmp_path / 'run'}"],
                             capture_output=True, text=True, timeout=300)
    assert refused.returncode == 1 and "chosen on the 'test' split" in refused.stderr
    assert "Traceback" not in refused.stderr


def test_chosen_parameters_are_checked(tmp_path):
    study = tmp_path / "study"
    (study / "0" / ".hydra").mkdir(parents=True)
    (study / "0" / ".hydra" / "config.yaml").write_text("eval: {split: val}\n")
    best = study / "optimization_results.yaml"
    best.write_text("best_params: {eval.methods.vitacman.estimator.k: 128}\n")
    assert selected_params([best]) == {"eval.methods.vitacman.estimator.k": 128}
    with pytest.raises(FileNotFoundError, match="no study result"):
        selected_params([tmp_path / "none.yaml"])
    best.write_text("best_params: {seed: 3}\n")
    with pytest.raises(ValueError, match="may set eval.methods"):
        selected_params([best])
    other = tmp_path / "other"
    shutil.copytree(study, other)
    best.write_text("best_params: {eval.methods.vitacman.estimator.k: 128}\n")
    (other / "optimization_results.yaml").write_text(
        "best_params: {eval.methods.vitacman.estimator.k: 64}\n")
    with pytest.raises(ValueError, match="chosen twice"):
        selected_params([best, other / "optimization_results.yaml"])
