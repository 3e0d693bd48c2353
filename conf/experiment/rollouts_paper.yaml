# @package _global_
# The full rollout benchmark: every movable part of the held-out PartNet-Mobility categories,
# every direction method (pass the trained checkpoints), the full 0-90 deg sweep.
#   vitacman-assets assets.source=partnet_mobility assets.partnet_dir=/data/partnet_mobility
#   vitacman-eval -m experiment=rollouts_paper eval.num_shards=64 'eval.shard=range(64)' \
#       hydra/launcher=submitit_slurm eval.methods.vitacman.checkpoint=... \
#       eval.methods.no_normal.checkpoint=... eval.methods.flowbot3d.checkpoint=...
defaults:
  - override /eval: rollout

eval:
  assets_index: ${paths.data_dir}/assets/partnet_mobility/seed_${seed}/index.json
  split: test
  grasp: view
  controllers: [tacman, open_loop, oracle]
  oracle_rotated_deg: [0, 15, 30, 45, 60, 75, 90]
  max_parts: null
  progress: true
  render:
    width: 640
    height: 480
