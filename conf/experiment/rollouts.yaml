# @package _global_
# The rollout table on the generated test categories (dishwasher, door, oven, table), small:
#   vitacman-assets assets.per_category=2 assets.categories=[dishwasher,door,oven,table]
#   vitacman-eval experiment=rollouts                       # a few minutes per part on 2 cores
#   vitacman-eval -m experiment=rollouts eval.num_shards=4 'eval.shard=range(4)' \
#       hydra/launcher=joblib                               # shards by object
defaults:
  - override /eval: rollout

eval:
  split: test
  grasp: view
  controllers: [tacman, open_loop, oracle]
  oracle_rotated_deg: [0, 30, 60, 90]
  max_parts: 8
