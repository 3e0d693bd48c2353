"""End-to-end rollouts (`eval.perception`): the chain's first failing link, the perceived masks
on a rendered view, and the end-to-end rows against their ground-truth-mask reference."""

import csv
import json

import pytest

from vitacman.eval.perceived import LINKS, PerceptionSettings, failed_link


@pytest.mark.parametrize("record, link", [
    ({"success": True, "reason": ""}, ""),
    ({"success": False, "reason": "detection: no detected part matches"}, "detection"),
    ({"success": False, "reason": "pairing: no handle is paired"}, "pairing"),
    ({"success": False, "reason": "grasp: no collision-free grasp"}, "grasp"),
    ({"success": False, "reason": "view: no movable part visible"}, "view"),
    ({"success": False, "reason": "direction: too few points"}, "direction"),
    # rolled out: a soft perception failure comes first, then the direction, then the rollout
    ({"success": False, "reason": "slip: shear", "opening_fraction": 0.1,
      "initial_error_deg": 80.0, "perception_flag": "grasp: 30 mm off"}, "grasp"),
    ({"success": False, "reason": "slip: shear", "opening_fraction": 0.1,
      "initial_error_deg": 80.0, "perception_flag": ""}, "direction"),
    ({"success": False, "reason": "slip: shear", "opening_fraction": 0.1,
      "initial_error_deg": 20.0}, "slip"),
    ({"success": False, "reason": "no pinch: only one pad touches the handle",
      "opening_fraction": 0.0, "initial_error_deg": 5.0}, "contact"),
    ({"success": False, "reason": "step budget: 900 ticks", "opening_fraction": 0.5,
      "initial_error_deg": 5.0}, "step budget"),
])
def test_a_failure_is_blamed_on_its_first_failing_link(record, link):
    assert failed_link(record, 60.0) == link
    assert link == "" or link in LINKS


@pytest.mark.parametrize("bad", [{"match_iou": 0.0}, {"handle_overlap": 1.5},
                                 {"handle_tolerance": -0.01}])
def test_bad_perception_settings_are_refused(bad):
    with pytest.raises(ValueError, match="eval.perception"):
        PerceptionSettings(**bad)


def _run(tmp_path, *overrides, parts=2):
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.config import compose
    from vitacman.eval.rollout import run_eval

    index = procedural_catalog(tmp_path / "assets", ["table"], 2).index_json
    cfg = compose("eval", ["eval=rollout", f"eval.assets_index={index}",
                           f"eval.max_parts={parts}", "eval.oracle_rotated_deg=[]",
                           "eval.controllers=[tacman]", "eval.progress=false",
                           "eval.gif.enabled=false", "eval.methods.oracle=null",
                           "eval.control.controllers.tacman.step=5e-4",
                           "eval.perception.enabled=true", "eval.perception.methods=[normal_only]",
                           *overrides])
    out = tmp_path / "out"
    run_eval(cfg, out)
    return (json.loads((out / "results.json").read_text()),
            list(csv.DictReader((out / "per_rollout.csv").open())),
            (out / "table.md").read_text())


def test_ground_truth_boxes_and_region_masks_open_what_the_reference_opens(renderer, tmp_path):
    """With the part-id images' boxes, the region masks on a rendered procedural drawer match
    the true part: the end-to-end rows grasp and open as the reference rows do, and the
    end-to-end cell recounts the per-rollout rows part by part."""
    results, rows, table = _run(tmp_path, "eval.perception.detector.name=ground_truth")
    e2e = [r for r in rows if r["method"] == "e2e:normal_only"]
    reference = {(r["object_id"], r["part"]): r for r in rows if r["method"] == "normal_only"}
    assert e2e and len(e2e) == len(reference)
    for r in e2e:  # the same part, classified once, the set shared with its reference
        assert r["set"] == reference[r["object_id"], r["part"]]["set"]
        assert r["perception"].startswith("ground_truth boxes, region")
        assert float(r["detection_iou"]) >= 0.5 and float(r["handle_overlap"]) >= 0.5
        assert r["link"] == ("" if r["success"] == "True" else r["link"]) and \
            (r["link"] == "" or r["link"] in LINKS)
    cell = results["end_to_end"]["e2e:normal_only/tacman"]
    main = [r for r in e2e if r["set"] == "main"]
    assert cell["parts"] == len(main) >= 1
    assert cell["e2e_successes"] == sum(r["success"] == "True" for r in main) >= 1
    assert cell["reference_successes"] == sum(
        reference[r["object_id"], r["part"]]["success"] == "True" for r in main)
    assert "### End to end from the rendered view" in table
    assert "e2e:normal_only/tacman" in table
    # the success-vs-error curves stay those of the ground-truth-mask rows
    curve = results["success_vs_error"]["curves"]["tacman"]
    assert sum(curve["n"]) == sum(1 for r in rows if r["perception"] == "ground_truth"
                                  and r["set"] == "main" and r["initial_error_deg"])


def test_a_learned_detector_that_finds_nothing_fails_every_part_at_detection(renderer, tmp_path):
    """`detector.name=learned` loads a vitacman-train checkpoint (an untrained tiny one, whose
    scores stay under a threshold of 1.01: no box): every end-to-end row fails at the detection
    link, none is rolled out, and the reference rows are unchanged."""
    from models.detector.conftest import TINY_NET  # tests/ is on sys.path
    from vitacman.models.detector.lightning import DetectorModule
    from vitacman.models.lightning import export_weights

    net = {**TINY_NET, "postprocess": {**TINY_NET["postprocess"], "score_threshold": 1.01}}
    checkpoint = export_weights(DetectorModule(model={"name": "detector", "kind": "detector",
                                                      "net": net}), tmp_path / "det.pt")
    results, rows, _ = _run(tmp_path, f"eval.perception.detector.checkpoint={checkpoint}",
                            parts=1)
    e2e = [r for r in rows if r["method"] == "e2e:normal_only"]
    assert e2e and all(r["link"] == "detection" and r["success"] == "False"
                       and r["opening_fraction"] == "" for r in e2e)
    assert "0 detected" in e2e[0]["reason"]
    links = results["end_to_end"]["e2e:normal_only/tacman"]["links"]
    assert links == {"detection": sum(r["set"] == "main" for r in e2e)}


def test_end_to_end_needs_a_method_that_runs_on_perceived_masks(tmp_path):
    from vitacman.eval.methods import build_methods
    from vitacman.eval.rollout import make_perception

    methods, _ = build_methods({"oracle": {"flow_source": "ground_truth", "estimator": {
        "_target_": "vitacman.direction.VitacmanEstimator"}}})
    with pytest.raises(ValueError, match="not among the methods run"):
        make_perception({"enabled": True, "methods": ["vitacman"]}, methods)
    with pytest.raises(ValueError, match="simulator's flow"):
        make_perception({"enabled": True, "methods": ["oracle"]}, methods)
    assert make_perception({"enabled": False, "methods": ["vitacman"]}, methods) is None
