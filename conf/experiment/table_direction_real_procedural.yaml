# @package _global_
# Which training data serves real objects, (b): table_direction_real with its three nets
# trained on procedural objects only (table_direction_cpu's 80 objects and 1,600 views at the
# same seed: the same nets), their estimators chosen on the real val split and scored on the
# same real held-out views as table_direction_real (same seed, same rendering: the samples
# pair one for one; vitacman-eval eval=compare):
#   vitacman-demo experiment=table_direction_real_procedural seed=0
# Results: docs/results/direction_real.md ("Which training data").
defaults:
  - table_direction_real

task_name: table_direction_real_procedural

demo:
  root: ${paths.output_dir}/table_direction_real_procedural/seed${seed}
  train:
    data: procedural
