# Several GPUs (one node or many, with num_nodes) with distributed data parallel.
# On SLURM combine with `hydra/launcher=submitit_slurm` and matching tasks_per_node / gpus_per_node.
defaults:
  - default

strategy: ddp
accelerator: gpu
devices: 4
num_nodes: 1
sync_batchnorm: true
use_distributed_sampler: true
