# @package _global_
# detector_real with the detector trained on procedural objects only (24 of each training
# category, 12 views each, joints anywhere in their range; the checkpoint chosen on their val
# views), scored on the same real held-out views (same seed, same rendering):
#   vitacman-demo experiment=detector_real_procedural
# Results: docs/results/detector_real.md.
defaults:
  - detector_real

task_name: detector_real_procedural

demo:
  root: ${paths.output_dir}/detector_real_procedural/seed${seed}
  detector:
    data: procedural
