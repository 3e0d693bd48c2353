"""Bad inputs to the entry points, tried as a new user would: each exits 1 with one line that
names what is wrong (no traceback), and the line is in the run's log too."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A text file posing as a checkpoint, a depth map saved as .npy, a colour image and a
    camera file."""
    from vitacman.capture import CameraParams, write_color, write_orbbec_ini
    from vitacman.geometry import Intrinsics

    root = tmp_path_factory.mktemp("bad")
    (root / "notes.ckpt").write_text("these are my notes, not weights\n")
    (root / "experiment").mkdir()  # a user's experiment folder (hydra.searchpath)
    (root / "experiment" / "mine.yaml").write_text(
        "# @package _global_\neval:\n  protocol:\n    min_points: fifty\n")
    (root / "boxes.json").write_text('[{"bbox": [1, 1, 5, 5], "category_id": 2}]')
    np.save(root / "depth.npy", np.ones((24, 32), np.float32))
    color = write_color(root / "color.png", np.zeros((36, 48, 3), np.uint8))
    camera = write_orbbec_ini(root / "camera.ini",
                              CameraParams(Intrinsics(40.0, 40.0, 23.5, 17.5, 48, 36),
                                           Intrinsics(30.0, 30.0, 15.5, 11.5, 32, 24)))
    return {"root": root, "text": root / "notes.ckpt", "npy": root / "depth.npy",
            "boxes": root / "boxes.json",
            "color": color, "camera": camera}


def capture_args(f, depth=None):
    return [f"capture.color={f['color']}", f"capture.depth={depth or f['npy']}",
            f"capture.camera={f['camera']}"]


CASES = {
    "text file as a flow checkpoint": (
        "vitacman-eval", lambda f: [f"eval.methods.vitacman.checkpoint={f['text']}"],
        "notes.ckpt: not a readable torch checkpoint"),
    "a protocol number that is text": (
        "vitacman-eval", lambda f: ["eval.protocol.min_points=abc"],
        "eval.protocol.min_points must be an integer, got 'abc' (its default is 50)"),
    "a number given as text, caught for every entry point": (
        "vitacman-build", lambda f: ["dataset.views_per_object=many"],
        "dataset.views_per_object must be an integer, got 'many' (its default is 2)"),
    "an experiment file setting a number to text": (
        "vitacman-eval", lambda f: [f"hydra.searchpath=[file://{f['root']}]", "experiment=mine"],
        "eval.protocol.min_points must be an integer, got 'fifty' (its default is 50); set by "
        "experiment=mine (eval config)"),
    "an integer given as a fraction": (
        "vitacman-eval", lambda f: ["eval.protocol.min_handle_pixels=2.5"],
        "eval.protocol.min_handle_pixels must be an integer, got 2.5 (its default is 20)"),
    "a list given as a number": (
        "vitacman-build", lambda f: ["dataset.splits=3"],
        "dataset.splits must be a list, got 3"),
    "a protocol key that does not exist": (
        "vitacman-eval", lambda f: ["+eval.protocol.min_pionts=10"],
        "eval.protocol: unknown key(s) ['min_pionts']"),
    "depth as .npy": (
        "vitacman-infer", lambda f: capture_args(f) + ["detector=prompts",
                                                       f"detector.prompts={f['boxes']}"],
        "depth.npy: not a readable image (formats read: PNG or JPG (8-bit colour), 16-bit PNG"),
    "text file as a detector checkpoint": (
        "vitacman-infer", lambda f: capture_args(f, f["color"]) + [
            f"detector.checkpoint={f['text']}"],
        "notes.ckpt: not a readable torch checkpoint"),
    "a depth refiner whose weights are not there": (
        "vitacman-infer", lambda f: capture_args(f, f["color"]) + [
            "detector=prompts", f"detector.prompts={f['boxes']}",
            "capture.depth_refiner=depth_anything_v2",
            f"capture.refiner.checkpoint={f['root'] / 'da2.pth'}"],
        "da2.pth: Depth Anything V2 checkpoint not found"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_one_clear_line_on_stderr_and_in_the_run_log(case, files, tmp_path):
    entry, args, message = CASES[case]
    done = subprocess.run([str(BIN / entry), *args(files), f"paths.output_dir={tmp_path}"],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 1, done.stderr[-1500:]
    assert message in done.stderr, done.stderr[-1500:]
    assert "Traceback" not in done.stderr + done.stdout
    logs = list(tmp_path.rglob("*.log"))
    if "unknown key" not in message:  # Hydra itself refuses a config before any run folder
        assert logs and any(message in p.read_text() for p in logs), [str(p) for p in logs]
