# @package _global_
# The direction table on the held-out categories of a built dataset (the demo's scale):
#   vitacman-assets assets.per_category=8 && vitacman-build dataset=small
#   vitacman-eval experiment=table_direction eval.methods.vitacman.checkpoint=... \
#       eval.methods.no_normal.checkpoint=... eval.methods.flowbot3d.checkpoint=...
#   vitacman-eval -m experiment=table_direction seed=0,1,2   (aggregate.md over seeds)
# The main table follows the paper's protocol (eval.protocol in conf/eval/direction.yaml); the
# other samples are reported as stress sets beside it.
eval:
  dataset: ${paths.data_dir}/datasets/small_procedural_seed${seed}/manifest.json
  split: test
  reference: vitacman
