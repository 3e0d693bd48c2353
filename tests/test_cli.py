"""The console entry points and Hydra's run directories and launchers, as a user runs them."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
APP = Path(__file__).parent / "hydra_app.py"

def run(*args, **kw):
    return subprocess.run([*map(str, args)], capture_output=True, text=True, timeout=120, **kw)


def test_unknown_evaluation_is_a_clear_error(tmp_path):
    done = run(BIN / "vitacman-eval", "eval.name=bogus", f"paths.output_dir={tmp_path}")
    assert done.returncode == 1 and "unknown eval=bogus" in done.stderr
    assert "compare, detection, direction, keep, rollout" in done.stderr
    assert "Traceback" not in done.stderr + done.stdout


def test_entry_point_help_and_bad_override(tmp_path):
    shown = run(BIN / "vitacman-train", "--cfg", "job", "trainer=ddp")  # composes, runs nothing
    assert shown.returncode == 0 and "strategy: ddp" in shown.stdout
    bad = run(BIN / "vitacman-train", "trainer=nonexistent")
    assert bad.returncode == 1 and "nonexistent" in bad.stderr


def test_single_run_directory(tmp_path):
    done = run(sys.executable, APP, f"paths.output_dir={tmp_path}", "seed=7")
    assert done.returncode == 0, done.stderr
    (job,) = (tmp_path / "eval" / "runs").glob("*/job.json")
    assert json.loads(job.read_text()) == {"seed": 7, "task": "eval", "split": "test"}


@pytest.mark.parametrize("launcher", ["basic", "joblib", "submitit_local"])
def test_multirun_sweeps_with_each_local_launcher(tmp_path, launcher):
    done = run(sys.executable, APP, "-m", f"hydra/launcher={launcher}",
               f"paths.output_dir={tmp_path}", "seed=0,1", "eval.split=val,test")
    assert done.returncode == 0, done.stderr
    jobs = sorted((tmp_path / "eval" / "multirun").glob("*/*/job.json"))
    got = sorted((j["seed"], j["split"]) for j in (json.loads(p.read_text()) for p in jobs))
    assert got == [(0, "test"), (0, "val"), (1, "test"), (1, "val")]
