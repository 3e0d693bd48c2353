"""The inference pipeline on a SAPIEN-rendered capture in the Orbbec format (a procedural
microwave, door opened 0.28 rad, a bar handle): detections, masks, pairs, grasps and directions
against the capture's ground truth (rendered part ids, the joint in the colour camera frame)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from capture.synthetic_scenes import microwave_capture  # tests/ is on sys.path (its conftest)
from vitacman.perception.detections import HOLDABLE, MOVABLE

BIN = Path(sys.executable).parent
ORACLE_TOL_DEG = 1.5   # the ground-truth flow's chord vs the tangent: 0.57 deg at 0.02 rad
NORMAL_TOL_DEG = 12.0  # Normal-only: the door's mean normal vs the arc at the handle (~8 deg)


def angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


@pytest.fixture(scope="module")
def capture(renderer, tmp_path_factory):
    return microwave_capture(tmp_path_factory, renderer)


@pytest.fixture(scope="module")
def frame(capture):
    from vitacman.capture import process_capture, read_capture

    _, paths = capture
    return process_capture(read_capture(paths["color"], paths["depth"], paths["camera"]))


def _run(frame, truth, masker, method):
    from vitacman.config import compose
    from vitacman.perception import GroundTruthDetector, load_gripper_config, run_pipeline
    from vitacman.perception.pipeline import make_direction_stage

    cfg = compose("infer", [f"method@direction={method}", "+gripper=default"])
    gripper, settings, home = load_gripper_config(cfg.gripper)
    stage = make_direction_stage(cfg.direction, truth)
    return run_pipeline(frame, GroundTruthDetector(truth.movable_ids, truth.holdable_ids), masker,
                        stage, gripper, home, settings)


def _handle_points(synthetic):
    """The rendered handle's points (colour camera's own render, colour frame)."""
    from vitacman.geometry import unproject_depth

    truth = synthetic.ground_truth
    points, valid = unproject_depth(synthetic.reference_depth.astype(np.float64),
                                    synthetic.camera.color.K)
    return points[(truth.holdable_ids == 1) & valid]


def _check_grasp(grasp, truth, handle_points):
    assert grasp is not None and grasp.valid
    g = grasp.grasp_point
    assert np.linalg.norm(handle_points - g, axis=1).min() < 0.01  # on the rendered handle
    # the fingers close across the handle: its points lie between them
    T_gripper_cam = np.linalg.inv(grasp.T_cam_gripper)
    local = handle_points @ T_gripper_cam[:3, :3].T + T_gripper_cam[:3, 3]
    assert (np.abs(local[:, 1]) < grasp.width / 2).mean() > 0.2
    # the approach goes into the door, against the way it opens at the handle
    assert grasp.approach @ truth.direction(1, g) < -0.9


def test_ground_truth_masks_recover_grasp_and_direction(capture, frame):
    from vitacman.perception import GroundTruthMasker

    synthetic, _ = capture
    truth = synthetic.ground_truth
    masker = GroundTruthMasker(truth.movable_ids, truth.holdable_ids)
    errors = {}
    for method in ("oracle", "normal_only"):
        result = _run(frame, truth, masker, method)
        (part,) = result.parts
        assert part.pair.holdable_index is not None and part.point_source == "grasp point"
        _check_grasp(part.grasp, truth, _handle_points(synthetic))
        assert np.linalg.norm(part.direction) == pytest.approx(1.0)
        errors[method] = angle_deg(part.direction, truth.direction(1, part.direction_point))
    print(f"direction error vs the joint: oracle {errors['oracle']:.2f} deg, "
          f"normal_only {errors['normal_only']:.2f} deg")
    assert errors["oracle"] < ORACLE_TOL_DEG and errors["normal_only"] < NORMAL_TOL_DEG


def test_region_masks_on_the_capture(capture, frame):
    from vitacman.perception import RegionMasker

    synthetic, _ = capture
    truth = synthetic.ground_truth
    result = _run(frame, truth, RegionMasker(), "oracle")
    (part,) = result.parts
    door = (truth.movable_ids == 1) | (truth.holdable_ids == 1)
    handle = truth.holdable_ids == 1
    ious = [(m & t).sum() / (m | t).sum()
            for m, t in ((part.pair.movable_mask, door), (part.pair.holdable_mask, handle))]
    print(f"region masks on the render: door IoU {ious[0]:.3f}, handle IoU {ious[1]:.3f}")
    assert ious[0] > 0.9 and ious[1] > 0.75
    _check_grasp(part.grasp, truth, _handle_points(synthetic))
    assert angle_deg(part.direction, truth.direction(1, part.direction_point)) < ORACLE_TOL_DEG


def test_a_part_without_handle_is_reported_with_reasons(capture, frame, tmp_path):
    from vitacman.perception import (
        GripperModel,
        GroundTruthDetector,
        GroundTruthMasker,
        run_pipeline,
        write_outputs,
    )
    from vitacman.perception.pipeline import make_direction_stage

    truth = capture[0].ground_truth

    class DoorsOnly(GroundTruthDetector):  # a detector that misses the handle
        def predict(self, rgb):
            det = super().predict(rgb)
            return det.select(det.labels == MOVABLE)

    stage = make_direction_stage({"name": "normal_only", "flow_source": None, "estimator": {
        "_target_": "vitacman.direction.NormalOnlyEstimator"}})
    result = run_pipeline(frame, DoorsOnly(truth.movable_ids, truth.holdable_ids),
                          GroundTruthMasker(truth.movable_ids, truth.holdable_ids), stage)
    (tmp_path / "masks").mkdir()
    for stale in ("pair_00_holdable.png", "pair_03_movable.png"):  # an earlier run's, here
        (tmp_path / "masks" / stale).write_bytes(b"from an earlier run")
    write_outputs(result, tmp_path, GripperModel())
    listed = {p[key] for p in json.loads((tmp_path / "pairs.json").read_text())["pairs"]
              for key in ("movable_mask", "holdable_mask") if p[key]}
    assert {f"masks/{p.name}" for p in (tmp_path / "masks").iterdir()} == listed
    (grasp,) = json.loads((tmp_path / "grasp_info.json").read_text())["pairs"]
    assert grasp["grasp"] is None and "no handle" in grasp["reason"]
    (direction,) = json.loads((tmp_path / "direction.json").read_text())["pairs"]
    assert direction["point_source"].startswith("movable centroid")
    d = np.asarray(direction["direction"])
    assert angle_deg(d, truth.direction(1, direction["point"])) < NORMAL_TOL_DEG
    (pair,) = json.loads((tmp_path / "pairs.json").read_text())["pairs"]
    assert pair["holdable"] is None and pair["holdable_mask"] is None


def _ply_counts(path):
    header = path.read_text().split("end_header")[0].split("\n")
    count = {line.split()[1]: int(line.split()[2]) for line in header
             if line.startswith("element")}
    return count["vertex"], count["face"]


def test_cli_writes_every_output(capture, tmp_path):
    import cv2

    synthetic, paths = capture
    truth = synthetic.ground_truth
    done = subprocess.run(
        [str(BIN / "vitacman-infer"), f"capture.color={paths['color']}",
         f"capture.depth={paths['depth']}", f"capture.camera={paths['camera']}",
         f"capture.ground_truth={paths['ground_truth']}", "detector=ground_truth",
         f"paths.output_dir={tmp_path}"], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    (run_dir,) = (tmp_path / "infer" / "runs").iterdir()
    expected = {"color.png", "depth.png", "depth_refined.png", "normals.png", "overlay.png",
                "scene.ply", "scene.html", "pairs.json", "grasp_info.json", "direction.json",
                "timings.json", "masks/pair_00_movable.png", "masks/pair_00_holdable.png",
                "official/holdable_bbox.json", "official/movable_bbox.json",
                "official/grasp_info.json", "official/direction.json",
                "official/holdable_mask/00000.png", "official/movable_mask/00000.png"}
    written = {str(p.relative_to(run_dir)) for p in run_dir.rglob("*") if p.is_file()}
    assert expected <= written, expected - written
    assert not [p for p in written if p.endswith(".tmp")]
    depth = cv2.imread(str(run_dir / "depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == truth.movable_ids.shape
    assert cv2.imread(str(run_dir / "normals.png")).shape == (*depth.shape, 3)
    mask = cv2.imread(str(run_dir / "masks/pair_00_holdable.png"), cv2.IMREAD_UNCHANGED) > 0
    assert (mask & (truth.holdable_ids == 1)).sum() / (mask | (truth.holdable_ids == 1)).sum() > 0.7

    direction = json.loads((run_dir / "direction.json").read_text())
    assert "normal_only" in direction["source"]  # no flow-net checkpoint given: says so
    (d,) = direction["pairs"]
    assert angle_deg(np.asarray(d["direction"]), truth.direction(1, d["point"])) < NORMAL_TOL_DEG
    (g,) = json.loads((run_dir / "grasp_info.json").read_text())["pairs"]
    T = np.asarray(g["grasp"]["T_cam_gripper"])
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    origin = np.asarray(g["grasp"]["grasp_point"]) + g["grasp"]["depth"] * T[:3, 2]
    np.testing.assert_allclose(T[:3, 3], origin, atol=1e-9)
    assert 0 < g["grasp"]["width"] < 0.085
    assert np.linalg.norm(_handle_points(synthetic) - g["grasp"]["grasp_point"], axis=1
                          ).min() < 0.01
    vertices, faces = _ply_counts(run_dir / "scene.ply")
    assert faces == 36 + 16  # one gripper (3 boxes of 12 triangles) and one arrow
    assert vertices > 1000
    assert "part 0: grasp width" in done.stdout
    # the authors' demo's files: same boxes, masks and direction; their gripper frame
    from vitacman.perception.gripper import GripperModel

    official = run_dir / "official"
    pairs = json.loads((run_dir / "pairs.json").read_text())["pairs"]
    assert json.loads((official / "movable_bbox.json").read_text()) == {
        "00000": pairs[0]["movable"]["box_xyxy"]}
    assert json.loads((official / "holdable_bbox.json").read_text()) == {
        "00000": pairs[0]["holdable"]["box_xyxy"]}
    assert json.loads((official / "direction.json").read_text()) == {"00000": d["direction"]}
    np.testing.assert_array_equal(cv2.imread(str(official / "holdable_mask" / "00000.png"), 0),
                                  cv2.imread(str(run_dir / "masks/pair_00_holdable.png"), 0))
    theirs = json.loads((official / "grasp_info.json").read_text())["00000"]
    pose, length = np.asarray(theirs["pose"]), GripperModel().finger_length
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(pose[:3, 0], T[:3, 2], atol=1e-12)  # x: the approach
    np.testing.assert_allclose(pose[:3, 1], T[:3, 1], atol=1e-12)  # y: the closing axis
    np.testing.assert_allclose(pose[:3, 3] + length * pose[:3, 0], T[:3, 3], atol=1e-12)
    assert theirs["width"] == g["grasp"]["width"] and theirs["depth"] == length
    timings = json.loads((run_dir / "timings.json").read_text())
    stages = ["capture", "refine", "detect", "masks", "pairing", "grasp", "flow", "estimator",
              "outputs"]
    assert list(timings["seconds"]) == stages and timings["parts"] == 1
    assert all(s >= 0 for s in timings["seconds"].values()) and timings["seconds"]["capture"] > 0
    assert timings["total"] == pytest.approx(sum(timings["seconds"].values()))
    for stage in stages:  # the table at the end of the run
        assert f"| {stage} | " in done.stdout
    page = (run_dir / "scene.html").read_text()
    assert "<script src=" not in page and "plotly" in page.lower()  # inlined: opens offline
    for trace in ("scene", "pair 0 movable", "pair 0 holdable", "pair 0 gripper",
                  "pair 0 direction"):
        assert f'"name":"{trace}"' in page, trace


def _copy(paths, tmp_path):
    for p in paths.values():
        shutil.copy(p, tmp_path / p.name)
    for name in ("gt_movable.png", "gt_holdable.png"):
        shutil.copy(paths["ground_truth"].parent / name, tmp_path / name)
    return {k: tmp_path / p.name for k, p in paths.items()}


def _compose(paths, *extra):
    from vitacman.config import compose

    return compose("infer", [f"capture.color={paths['color']}", f"capture.depth={paths['depth']}",
                             f"capture.camera={paths['camera']}", *extra])


def test_bad_inputs_are_errors_naming_the_file(capture, tmp_path):
    import cv2

    from vitacman.capture import CaptureError
    from vitacman.perception import run_from_config

    paths = _copy(capture[1], tmp_path)
    gt = ["detector=ground_truth", f"capture.ground_truth={paths['ground_truth']}"]
    out = tmp_path / "out"
    with pytest.raises(CaptureError, match=r"nothere\.png: file not found"):
        run_from_config(_compose({**paths, "color": tmp_path / "nothere.png"}, *gt), out)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"\x89PNG but not really")
    with pytest.raises(CaptureError, match=r"junk\.png: not a readable image"):
        run_from_config(_compose({**paths, "depth": junk}, *gt), out)
    zero = tmp_path / "zero.png"
    cv2.imwrite(str(zero), np.zeros(cv2.imread(str(paths["depth"]), -1).shape, np.uint16))
    with pytest.raises(CaptureError, match=r"zero\.png: depth image is all zero"):
        run_from_config(_compose({**paths, "depth": zero}, *gt), out)
    ini = tmp_path / "no_cy.ini"
    text = paths["camera"].read_text().split("[DepthIntrinsic]")
    ini.write_text(text[0] + "[DepthIntrinsic]" + text[1].replace("cy=", "c_y=", 1))
    with pytest.raises(CaptureError, match=r"no_cy\.ini: missing key 'cy' in section "
                                           r"\[DepthIntrinsic\]"):
        run_from_config(_compose({**paths, "camera": ini}, *gt), out)
    small = tmp_path / "small_color.png"
    cv2.imwrite(str(small), np.zeros((10, 12, 3), np.uint8))
    with pytest.raises(CaptureError, match=r"small_color\.png: image is 12x10 but"):
        run_from_config(_compose({**paths, "color": small}, *gt), out)
    # ground truth of another image size
    cv2.imwrite(str(tmp_path / "gt_movable.png"), np.zeros((10, 12), np.uint16))
    cv2.imwrite(str(tmp_path / "gt_holdable.png"), np.zeros((10, 12), np.uint16))
    with pytest.raises(CaptureError, match=r"ground_truth\.json: part-id images are 12x10"):
        run_from_config(_compose(paths, *gt), out)
    assert not out.exists()  # nothing written for a bad input


def test_stage_settings_fail_before_the_capture_is_read(tmp_path):
    from vitacman.perception import run_from_config

    fake = {k: tmp_path / f"nothere_{k}" for k in ("color", "depth", "camera")}
    with pytest.raises(ValueError, match=r"no detector checkpoint: pass detector\.checkpoint"):
        run_from_config(_compose(fake), tmp_path)
    with pytest.raises(FileNotFoundError, match=r"detector checkpoint .*det\.ckpt does not"):
        run_from_config(_compose(fake, f"detector.checkpoint={tmp_path / 'det.ckpt'}"), tmp_path)
    with pytest.raises(ValueError, match="ground truth"):
        run_from_config(_compose(fake, "detector=ground_truth"), tmp_path)
    with pytest.raises(ValueError, match=r"ground-truth flow: pass capture\.ground_truth"):
        run_from_config(_compose(fake, "method@direction=oracle"), tmp_path)
    from vitacman.config import compose

    with pytest.raises(ValueError, match=r"missing capture\.color, capture\.depth"):
        run_from_config(compose("infer"), tmp_path)


def test_a_flow_net_checkpoint_feeds_the_estimator(capture, frame, tmp_path):
    """An (untrained, tiny) flow net in the exported format: its flow reaches the estimator,
    zero off the part (masked output), and the source names the checkpoint."""
    import torch

    from vitacman.config import compose
    from vitacman.models.nets import build_net
    from vitacman.perception import (
        GroundTruthDetector,
        GroundTruthMasker,
        PipelineSettings,
        run_pipeline,
    )
    from vitacman.perception.pipeline import make_direction_stage

    tiny = {"in_features": ["mask", "normals"], "head": [16], "dropout": 0.0, "mask_output": True,
            "sa": [{"npoint_ratio": 4, "radii": [0.05, 0.1], "nsamples": [8, 8],
                    "mlps": [[8], [8]]}] * 4, "fp": [[16], [16], [16], [16]]}
    config = {"name": "flownet", "kind": "vitacman", "net": tiny}
    net = build_net(config)
    torch.manual_seed(0)
    for p in net.parameters():  # random weights everywhere (the head starts at zero)
        p.data.normal_(0.0, 0.3)
    ckpt = tmp_path / "model.pt"
    torch.save({"model": net.state_dict(), "name": "flownet", "config": config}, ckpt)
    cfg = compose("infer", [f"direction.checkpoint={ckpt}", "direction.num_points=1024"]).direction
    stage = make_direction_stage(cfg)
    assert str(ckpt) in stage.source and stage.estimator.name == "vitacman"
    truth = capture[0].ground_truth
    seen = []

    class Recording:  # the stage's own flow, recorded on its way to the estimator
        def __call__(self, cloud, pair):
            flow = stage.flow(cloud, pair)
            seen.append((cloud, flow))
            return flow

    result = run_pipeline(frame, GroundTruthDetector(truth.movable_ids, truth.holdable_ids),
                          GroundTruthMasker(truth.movable_ids, truth.holdable_ids),
                          stage.__class__(stage.estimator, Recording(), stage.source),
                          settings=PipelineSettings(max_points=2000))
    ((cloud, flow),) = seen
    assert flow.shape == cloud.points.shape and np.isfinite(flow).all()
    assert not flow[~cloud.movable].any() and flow[cloud.movable].any()
    (part,) = result.parts
    assert (part.direction is not None) != bool(part.direction_reason)
    wrong = compose("infer", ["method@direction=flowbot3d", f"direction.checkpoint={ckpt}"])
    with pytest.raises(ValueError, match="flowbot3d"):
        make_direction_stage(wrong.direction)


def test_a_learned_detector_checkpoint_runs_through_the_pipeline(capture, frame, tmp_path):
    """The `detector=learned` path: a vitacman-train detector checkpoint (an untrained tiny one:
    this checks the wiring, not accuracy) gives boxes in the capture's pixels, and the pipeline
    runs on them with the region masks."""
    from models.detector.conftest import TINY_NET  # tests/ is on sys.path
    from vitacman.models.detector.lightning import DetectorModule
    from vitacman.models.lightning import export_weights
    from vitacman.perception import RegionMasker, run_pipeline
    from vitacman.perception.pipeline import make_detector, make_direction_stage

    net = {**TINY_NET, "postprocess": {"score_threshold": 0.0, "nms_iou": 0.7, "top_k": 20,
                                       "max_detections": 10}}
    module = DetectorModule(model={"name": "detector", "kind": "detector", "net": net})
    checkpoint = export_weights(module, tmp_path / "model.pt")
    detector = make_detector({"name": "learned", "checkpoint": str(checkpoint)})
    detections = detector.predict(frame.rgb)
    height, width = frame.rgb.shape[:2]
    assert detections.image_size == (height, width) and 0 < len(detections) <= 10
    assert (detections.boxes_xyxy[:, [0, 2]] <= width).all()
    assert (detections.boxes_xyxy[:, [1, 3]] <= height).all()
    stage = make_direction_stage({"name": "normal_only", "flow_source": None, "estimator": {
        "_target_": "vitacman.direction.NormalOnlyEstimator"}})
    result = run_pipeline(frame, detector, RegionMasker(), stage)
    assert len(result.detections) == len(detections)
    # the two-stage detector: handles from a handle detector on the parts' crops
    handle_net = {**net, "image_size": [64, 64], "part_crops": {"margin": 0.15}}
    handles = export_weights(DetectorModule(model={"name": "detector", "kind": "detector",
                                                   "net": handle_net}), tmp_path / "handles.pt")
    cascade = make_detector({"name": "learned", "checkpoint": str(checkpoint),
                             "handle_checkpoint": str(handles),
                             "cascade": {"part_score_threshold": 0.0}})
    assert cascade.margin == 0.15 and not cascade.parts.settings["hflip_tta"]
    mirrored = make_detector({"name": "learned", "checkpoint": str(checkpoint),
                              "handle_checkpoint": str(handles), "hflip_tta": True})
    assert mirrored.parts.settings["hflip_tta"] and mirrored.handles.settings["hflip_tta"]
    assert make_detector({"name": "learned", "checkpoint": str(checkpoint),
                          "hflip_tta": True}).settings["hflip_tta"]
    recorded = export_weights(DetectorModule(model={"name": "detector", "kind": "detector", "net": {
        **net, "postprocess": {**net["postprocess"], "hflip_tta": True}}}), tmp_path / "tta.pt")
    assert make_detector({"name": "learned", "checkpoint": str(recorded),
                          "hflip_tta": None}).settings["hflip_tta"]     # null: as recorded
    assert not make_detector({"name": "learned", "checkpoint": str(recorded),
                              "hflip_tta": False}).settings["hflip_tta"]
    two_stage = cascade.predict(frame.rgb)
    assert two_stage.image_size == (height, width) and (two_stage.labels == HOLDABLE).any()
    assert (two_stage.boxes_xyxy[:, [0, 2]] <= width).all()


def test_box_prompts_drive_the_pipeline_on_the_sensor_format(capture, tmp_path):
    """detector=prompts: hand-drawn boxes (here the boxes of the rendered part ids, moved into
    the raw colour image through the lens distortion) -> region masks, a paired handle, a grasp
    and a Normal-only direction within its tolerance of the truth."""
    import cv2

    from vitacman.perception.masks import box_of_mask

    synthetic, paths = capture
    truth, cam = synthetic.ground_truth, synthetic.camera
    prompts = []
    for category, ids in ((MOVABLE, truth.movable_ids), (HOLDABLE, truth.holdable_ids)):
        x0, y0, x1, y1 = box_of_mask(ids == 1)
        corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]], np.float64) - 0.5
        rays = cv2.undistortPoints(corners[:, None], cam.color.K, None)[:, 0]  # K^-1, no lens
        raw = cv2.projectPoints(np.c_[rays, np.ones(4)], np.zeros(3), np.zeros(3),
                                cam.color.K, cam.color_distortion)[0][:, 0] + 0.5
        lo, hi = raw.min(0), raw.max(0)
        prompts.append({"bbox": [*lo.tolist(), *(hi - lo).tolist()], "category_id": int(category),
                        "score": 0.9})
    boxes = tmp_path / "boxes.json"
    boxes.write_text(json.dumps(prompts))
    done = subprocess.run(
        [str(BIN / "vitacman-infer"), f"capture.color={paths['color']}",
         f"capture.depth={paths['depth']}", f"capture.camera={paths['camera']}",
         "detector=prompts", f"detector.prompts={boxes}", "mask=region",
         f"paths.output_dir={tmp_path}"], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    (run_dir,) = (tmp_path / "infer" / "runs").iterdir()
    (pair,) = json.loads((run_dir / "pairs.json").read_text())["pairs"]
    assert pair["holdable"] is not None and pair["movable"]["score"] == pytest.approx(0.9)
    mask = cv2.imread(str(run_dir / pair["movable_mask"]), cv2.IMREAD_UNCHANGED) > 0
    door = truth.movable_ids == 1
    assert (mask & door).sum() / (mask | door).sum() > 0.8
    (g,) = json.loads((run_dir / "grasp_info.json").read_text())["pairs"]
    assert g["grasp"] is not None, g["reason"]
    (d,) = json.loads((run_dir / "direction.json").read_text())["pairs"]
    assert angle_deg(np.asarray(d["direction"]), truth.direction(1, d["point"])) < NORMAL_TOL_DEG

    bad = tmp_path / "bad.json"
    for entries, message in (([], "no boxes"),
                             ([{"bbox": [1, 1, 5, 5], "category_id": 3}], "category_id 3"),
                             ([{"bbox": [-4, 1, 5, 5], "category_id": 2}], "reaches outside")):
        bad.write_text(json.dumps(entries))
        failed = subprocess.run(
            [str(BIN / "vitacman-infer"), f"capture.color={paths['color']}",
             f"capture.depth={paths['depth']}", f"capture.camera={paths['camera']}",
             "detector=prompts", f"detector.prompts={bad}", f"paths.output_dir={tmp_path}"],
            capture_output=True, text=True, timeout=180)
        assert failed.returncode == 1 and message in failed.stderr, failed.stderr[-500:]
        assert "Traceback" not in failed.stderr


def test_a_recipe_folder_gives_its_nets_and_the_settings_chosen_on_val(capture, tiny_demo,
                                                                       tmp_path):
    """recipe=<a finished seed folder of vitacman-demo>, moved elsewhere: the direction
    method takes its checkpoint, training density, passes and the k its val study chose; a
    direction.* key on the command line wins; the lines say what the recipe set."""
    import yaml

    from vitacman.perception.recipe import read_recipe

    _, demo = tiny_demo
    moved = tmp_path / "recipe"
    for part in ("direction/stage.json", "train_flownet/checkpoints/best.ckpt",
                 "select_vitacman/optimization_results.yaml",
                 "select_no_normal/optimization_results.yaml"):
        (moved / part).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(demo.root / part, moved / part)
    chosen = yaml.safe_load((moved / "select_vitacman" / "optimization_results.yaml"
                             ).read_text())["best_params"]["eval.methods.vitacman.estimator.k"]
    recipe = read_recipe(moved, "vitacman")
    assert recipe["checkpoint"] == str(moved / "train_flownet" / "checkpoints" / "best.ckpt")
    assert recipe["num_points"] == 256 and recipe["estimator.k"] == chosen
    _, paths = capture
    done = subprocess.run(
        [str(BIN / "vitacman-infer"), f"recipe={moved}", f"capture.color={paths['color']}",
         f"capture.depth={paths['depth']}", f"capture.camera={paths['camera']}",
         f"capture.ground_truth={paths['ground_truth']}", "detector=ground_truth",
         "direction.passes=2", f"paths.output_dir={tmp_path}"],
        capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    (line,) = [x for x in done.stdout.splitlines() if x.startswith("recipe:")]
    assert f"direction.checkpoint={recipe['checkpoint']}" in line
    assert "direction.num_points=256" in line and f"direction.estimator.k={chosen}" in line
    assert "passes" not in line  # given on the command line
    (run_dir,) = (tmp_path / "infer" / "runs").iterdir()
    source = json.loads((run_dir / "direction.json").read_text())["source"]
    assert recipe["checkpoint"] in source
    with pytest.raises(ValueError, match="no direction/stage.json"):
        read_recipe(tmp_path / "nothing", "vitacman")
    with pytest.raises(ValueError, match="no learned method 'normal_only'"):
        read_recipe(moved, "normal_only")


def test_the_official_detector_runs_through_the_pipeline(capture, tmp_path):
    """detector=official with its two files (random weights at reduced width, the release's
    names): the capture goes through detection, masks, pairing and the outputs."""
    from dataclasses import asdict

    from models.detector.test_official import SMALL, released_files
    from vitacman.perception import run_from_config

    _, backbone, detr = released_files(tmp_path)
    _, paths = capture
    arch = ",".join(f"{k}:{v}" for k, v in asdict(SMALL).items())
    cfg = _compose(paths, "detector=official", f"detector.checkpoint={detr}",
                   f"detector.backbone_checkpoint={backbone}", f"detector.architecture={{{arch}}}",
                   "detector.score_threshold=0.0", "mask=region")
    result, written = run_from_config(cfg, tmp_path / "run")
    assert len(result.detections.boxes_xyxy) > 0 and written["pairs"].is_file()
    assert set(result.detections.labels.tolist()) <= {HOLDABLE, MOVABLE}
    with pytest.raises(ValueError, match="detector.backbone_checkpoint"):
        run_from_config(_compose(paths, "detector=official", f"detector.checkpoint={detr}"),
                        tmp_path / "run")


def test_sam2_and_depth_anything_run_through_the_pipeline(capture, tmp_path):
    """mask=sam2 and capture.depth_refiner=depth_anything_v2, each a released-layout file of a
    reduced-width model (random weights), through vitacman-infer's config: the refined depth
    fitted to the sensor, one SAM2 mask a box, the stage timings."""
    from dataclasses import asdict

    import torch

    from capture.test_depth_anything import SMALL as DA_SMALL
    from capture.test_depth_anything import released_state as da_state
    from perception.test_sam2_model import SMALL as SAM_SMALL
    from perception.test_sam2_model import released_state as sam_state
    from vitacman.capture.depth_anything import build_model
    from vitacman.perception import run_from_config

    pytest.importorskip("transformers", reason="the `vision` extra (make setup installs it)")
    torch.manual_seed(0)
    depth_file, sam_file = tmp_path / "da2.pth", tmp_path / "sam2.pt"
    torch.save(da_state(build_model(DA_SMALL), DA_SMALL), depth_file)
    torch.save({"model": sam_state(SAM_SMALL)[0]}, sam_file)

    def mapping(layout):
        return "{" + ",".join(f"{k}:{list(v) if isinstance(v, tuple) else v}"
                              for k, v in asdict(layout).items()) + "}"

    synthetic, paths = capture
    cfg = _compose(paths, f"capture.ground_truth={paths['ground_truth']}",
                   "detector=ground_truth", "mask=sam2", f"mask.sam2.checkpoint={sam_file}",
                   f"mask.sam2.size={mapping(SAM_SMALL)}",
                   "capture.depth_refiner=depth_anything_v2",
                   f"capture.refiner.checkpoint={depth_file}", "~capture.refiner.model",
                   f"+capture.refiner.model={mapping(DA_SMALL)[:-1]},input_size:70}}")
    result, written = run_from_config(cfg, tmp_path / "run")
    refined = result.frame.refinement
    assert np.isfinite(refined.scale) and refined.inliers.any()
    assert result.frame.depth.shape == synthetic.ground_truth.movable_ids.shape
    masks = result.detections.masks
    assert masks.shape == (len(result.detections), *result.frame.depth.shape)
    assert masks.dtype == bool and len(result.detections) >= 2
    assert result.mask_stage.startswith("sam2")
    timings = json.loads(written["timings"].read_text())
    assert {"refine", "masks"} <= set(timings["seconds"])
