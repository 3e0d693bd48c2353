"""The demo end to end at a tiny size: every stage runs for real, the report has every section
and file, and a second run reuses every stage."""

import re
from pathlib import Path

import pytest

from vitacman.demo import run_demo

pytestmark = pytest.mark.slow

SECTIONS = ("## Stages", "## Dataset", "## Training", "## Settings chosen on the val split",
            "## Direction estimation",
            "## Tactile rollouts", "## Configuration")


def demo_cli(root: Path, job_dir: Path, *overrides: str):
    """`vitacman-demo` on the tiny demo's options in `root` (job folder `job_dir`); it must
    exit 0. Returns the finished process (its stdout)."""
    import json
    import subprocess
    import sys

    from tests.conftest import TINY_DEMO

    args = [f"demo.root={root}", *(f"{k}={json.dumps(v)}" for k, v in TINY_DEMO.items()),
            *overrides, f"hydra.run.dir={job_dir}"]
    done = subprocess.run([str(Path(sys.executable).parent / "vitacman-demo"), *args],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def test_every_stage_runs_and_the_report_has_every_section(tiny_demo):
    cfg, result = tiny_demo
    partnet = Path(cfg.demo.partnet.dir).is_dir()  # ../shared's real object, where present
    assert [r.name for r in result.records] == [
        "assets", "dataset", "train_flownet", "train_flownet_no_normal", "train_flowbot3d",
        "select_vitacman", "select_no_normal", "direction", "rollout",
        *(["partnet_assets", "partnet_dataset", "partnet_direction"] if partnet else [])]
    assert not any(r.reused for r in result.records)
    assert all(r.seconds > 0 and (r.folder / "stage.json").is_file() for r in result.records)
    report = result.report_md.read_text()
    for section in SECTIONS:
        assert section in report, section
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    for expected in ("training_curves.png", "direction/violin.png",
                     "direction/flow_vs_error.png",  # eval.diagnose_flow=true
                     "rollout/success_vs_error.png", "rollout/rollout.gif"):
        assert expected in images, (expected, images)
    assert all((result.root / image).is_file() for image in images)
    for record in result.records:  # each stage's exact command is in the report
        assert record.command in report
    page = result.report_html.read_text()
    assert page.count("base64,") == len(images) and 'base64,"' not in page
    assert "| flownet | 1 |" in report  # one epoch, read back from the CSV logger
    assert "Ordering shown (main table, mean deg):" in report
    assert "Learned flow against the true flow" in report  # eval.diagnose_flow=true
    assert ("## Direction estimation on real PartNet-Mobility objects" in report) == partnet


def test_the_direction_stage_takes_the_settings_chosen_on_val(tiny_demo):
    """Each select_<method> stage is an Optuna study on the val split; the direction stage
    scores the test split with the winners (recorded in its results.json)."""
    import json

    from omegaconf import OmegaConf

    _, result = tiny_demo
    chosen = {}
    for name in ("select_vitacman", "select_no_normal"):
        best = OmegaConf.load(result.root / name / "optimization_results.yaml")
        chosen.update(best.best_params)
        trial = OmegaConf.load(next((result.root / name).glob("*/.hydra/config.yaml")))
        assert trial.eval.split == "val"
    results = json.loads((result.root / "direction" / "results.json").read_text())
    assert set(chosen) == {"eval.methods.vitacman.estimator.k",
                           "eval.methods.no_normal.estimator.k"}
    assert results["hparams"] == chosen


def test_a_second_run_reuses_every_stage(tiny_demo):
    cfg, first = tiny_demo
    again = run_demo(cfg, log=lambda line: None)
    assert all(r.reused for r in again.records)
    assert [r.key for r in again.records] == [r.key for r in first.records]
    assert again.report_md.read_text() != ""


def test_the_cli_reuses_every_stage_and_keeps_the_results_for_a_seed_aggregate(tiny_demo,
                                                                                tmp_path):
    """`vitacman-demo` with the same options reuses every stage and copies the direction
    stage's results into its job folder (what the aggregate over `-m seed=...` reads)."""
    _, result = tiny_demo
    done = demo_cli(result.root, tmp_path)
    n = len(result.records)
    assert f"({n} of {n} stages reused)" in done.stdout
    for name in ("results.json", "per_sample.csv"):
        assert (tmp_path / name).read_bytes() == (result.root / "direction" / name).read_bytes()
    assert not (tmp_path / "direction_extra").exists()  # no such stage in the tiny demo


def test_until_stops_the_chain_after_the_named_stage(tiny_demo, tmp_path):
    """`vitacman-demo demo.until=select_no_normal` runs (here: reuses) the stages up to the val
    studies and no further: no held-out table in its report, no results for a seed aggregate."""
    cfg, result = tiny_demo
    names = [r.name for r in result.records]
    try:
        done = demo_cli(result.root, tmp_path, "demo.until=select_no_normal")
        n = names.index("select_no_normal") + 1
        assert f"({n} of {n} stages reused)" in done.stdout
        report = result.report_md.read_text()
        assert "## Settings chosen on the val split" in report
        assert "## Direction estimation" not in report and "| direction |" not in report
        assert not (tmp_path / "results.json").exists()
    finally:  # the shared run's full report back for the other tests
        run_demo(cfg, log=lambda line: None)
