# @package _global_
# Which training data serves real objects, (c): table_direction_real with its three nets
# trained on the real training objects and table_direction_cpu's procedural objects together
# (the union of both datasets' train and val views), chosen on the real val split and scored
# on the same real held-out views (vitacman-eval eval=compare pairs them):
#   vitacman-demo experiment=table_direction_real_both seed=0
# Results: docs/results/direction_real.md ("Which training data").
defaults:
  - table_direction_real

task_name: table_direction_real_both

demo:
  root: ${paths.output_dir}/table_direction_real_both/seed${seed}
  train:
    data: both
