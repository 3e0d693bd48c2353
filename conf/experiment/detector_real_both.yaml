# @package _global_
# detector_real with the detector trained on the real training objects and
# detector_real_procedural's procedural objects together (the checkpoint chosen on the real
# val views), scored on the same real held-out views:
#   vitacman-demo experiment=detector_real_both
# Results: docs/results/detector_real.md.
defaults:
  - detector_real

task_name: detector_real_both

demo:
  root: ${paths.output_dir}/detector_real_both/seed${seed}
  detector:
    data: both
