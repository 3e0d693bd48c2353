# @package _global_
# The paper's direction table on real PartNet-Mobility objects, one command (vitacman-demo's
# stage chain, as table_direction_cpu has it):
#   vitacman-demo experiment=table_direction_real                 # one seed
#   vitacman-demo -m experiment=table_direction_real seed=0,1,2   # seeds, then aggregate.md
# Stages: the 115 real objects of demo.assets.partnet_dir indexed in place (handles and classes
# from PartNet's own hierarchy, vitacman.assets.hierarchy; the paper's split: storage
# furniture, microwaves, trash cans and the refrigerator train, 8:2 train/val by object;
# tables, ovens, dishwashers and doors held out; Box and KitchenPot extra, test only), rendered
# (30 views a training object, so the nets see about as many views as table_direction_cpu's;
# 20 for val and test), the three nets trained on them with table_direction_cpu's recipe
# (40 epochs, averaged weights, 8 deals of the points), the estimators' neighbourhood chosen
# on the val split, then the held-out categories scored once under the main protocol, and the
# extra categories as their own table (direction_extra). Every stage resumes after a kill.
# Results and every scoring of the test split: docs/results/direction_real.md.
defaults:
  - table_direction_cpu

task_name: table_direction_real

demo:
  root: ${paths.output_dir}/table_direction_real/seed${seed}
  assets:
    source: partnet_mobility
    partnet_dir: ${oc.env:VITACMAN_PARTNET_PUBLIC_DIR,${paths.root_dir}/../shared/assets/partnet_mobility_public}
    overrides: []
  dataset:
    overrides: [dataset=small, dataset.views_per_object=20,
                "dataset.split_cameras={train: {views_per_object: 30}}"]
  direction_val:
    enabled: false             # the protocol of docs/results/direction_real.md has no such stage
  direction:
    overrides: [eval.diagnose_flow=true, eval.max_points=4096,
                "eval.categories=[dishwasher,door,oven,table]"]
  direction_extra:
    categories: [box, kitchen_pot]
    overrides: [eval.diagnose_flow=true, eval.max_points=4096]
  rollout:
    enabled: false             # rollouts on the real objects: experiment=rollouts_real (to come)
