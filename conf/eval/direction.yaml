# The direction table: every method on every (view, movable part) of a split.
#   vitacman-eval eval=direction eval.dataset=data/datasets/<name>/manifest.json
#   vitacman-eval eval.methods.vitacman.checkpoint=outputs/train/.../last.ckpt
defaults:
  - /method@methods.flowbot3d: flowbot3d
  - /method@methods.normal_only: normal_only
  - /method@methods.no_normal: no_normal
  - /method@methods.vitacman: vitacman
  - /method@methods.oracle: oracle

name: direction
dataset: ${paths.data_dir}/datasets/smoke_procedural_seed${seed}/manifest.json
split: test               # the held-out categories
reference: vitacman       # tested against every other method (one-sided, paired)
min_points: 50            # parts with fewer visible points are not evaluated
progress: true
