# The direction table: every method on every (view, movable part) of a split. A variant of
# Ours beside it: vitacman-eval +method@eval.methods.vitacman_signed=vitacman_signed ...
# (or vitacman_normal_signed: docs/direction_benchmark.md)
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
categories: null          # a list: only these object categories' views (null: all of the split)
reference: vitacman       # tested against every other method (one-sided, paired)
# The main table follows the paper's protocol. Its criteria were fixed here, from the paper
# and from the learning-free methods (Normal-only, the oracle), before any learned method's
# result was looked at; never tune them on test results. Why: the paper's movable/holdable
# labels come from GAPartNet annotations, whose movable classes are door, drawer and lid
# fronts (no racks, trays or levers); its pipeline estimates a direction only for a movable
# mask paired with a detected handle; a front seen edge-on or from behind shows no face to
# estimate from, and is not a view a robot about to grasp it would take. Every other sample
# is still scored, in the stress set of its exclusion reason (vitacman.eval.protocol).
protocol:
  fronts: [hinge_door, slider_drawer, hinge_lid, slider_lid]   # GAPartNet's movable fronts
  levers: [hinge_handle]  # GAPartNet's door levers: a joint of their own, not a front
  min_points: 50          # points of the part in the view's cloud
  min_handle_pixels: 20   # a visible handle: as many pixels as detector=ground_truth reports
  pairing_min_ratio: 0.8  # share of the handle on its part's mask (perception's pairing rule)
  max_view_angle_deg: 75.0  # opening direction at the centroid vs. the direction to the camera
progress: true
shard: 0                  # this job's shard: a contiguous block of the split's views ...
num_shards: 1             # ... out of this many; a multirun of the shards is merged at its end
                          # into one table (the same as unsharded): -m eval.num_shards=2
                          # 'eval.shard=range(2)' hydra/launcher=joblib
max_points: null          # each view cut to at most this many points (seeded) before scoring;
                          # null: all of them (the dataset's dataset.max_points)
only_main: false          # true: score the main table's samples only (studies: the objective)
diagnose_flow: false      # true: flow_diagnosis.md, the learned flows against the true flow
# Hyperparameters chosen on the val split (vitacman.eval.selection, conf/hparams_search/):
objective: null           # a method: vitacman-eval returns its main-table mean (the study's
                          # objective) and writes objective.json
failure_deg: 90.0         # a failure counts as this in the objective (a random direction's mean)
hparams_from: []          # optimization_results.yaml of val studies: their best_params are set
