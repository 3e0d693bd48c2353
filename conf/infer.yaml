# Primary config of vitacman-infer: a captured colour image, depth image and camera file ->
# detections, masks, holdable/movable pairs, grasps and interaction directions.
#   vitacman-infer capture.color=c.png capture.depth=d.png capture.camera=CameraParam.ini \
#       detector.checkpoint=.../best.ckpt direction.checkpoint=.../best.ckpt
# The gripper: conf/gripper/default.yaml unless `+gripper=default gripper.<key>=...` is given.
defaults:
  - paths: default
  - hydra: default
  - capture: default
  - detector: learned
  - mask: auto
  - method@direction: vitacman   # its flow net; without direction.checkpoint: normal_only
  - _self_
  - experiment: null

task_name: infer
seed: 0
# a finished seed folder of vitacman-demo experiment=table_direction_* (outputs/<task>/seed<N>):
# the direction method takes that run's nets, training density, passes and the settings chosen
# on its val split (e.g. the Kabsch k); direction.* keys on the command line still win
recipe: null
pipeline:
  min_pair_ratio: 0.8            # a handle pairs with the movable mask covering this much of it
  max_points: 60000              # per-part cloud (grasp and direction), a regular pixel stride
  ply_stride: 2                  # scene.ply: every 2nd pixel's point
  arrow_length: 0.1              # metres, direction arrows in scene.ply and overlay.png
  ground_truth_flow_delta: 0.02  # direction=oracle on a synthetic capture: its GT flow's opening
