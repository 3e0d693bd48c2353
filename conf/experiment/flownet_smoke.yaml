# @package _global_
# Minutes on 2 CPU cores: 1024-point clouds, a narrow network, a fixed 3-minute training budget
# (trainer.max_time; max_epochs is only an upper bound), decoded views cached in memory and one
# torch thread (measured on 2 cores: two threads step 1.3x faster when the machine is quiet but
# 4-16x slower when other processes load it; one thread reaches max_epochs in 3 min on a quiet
# machine); the default for tests and the demo.
#   vitacman-train experiment=flownet_smoke datamodule.dataset=<a vitacman-build root>
model:
  net:
    sa:
      - {npoint_ratio: 4, radii: [0.05, 0.1], nsamples: [16, 32], mlps: [[16, 16], [16, 16]]}
      - {npoint_ratio: 4, radii: [0.1, 0.2], nsamples: [16, 32], mlps: [[32, 32], [32, 32]]}
      - {npoint_ratio: 4, radii: [0.2, 0.4], nsamples: [16, 32], mlps: [[64, 64], [64, 64]]}
      - {npoint_ratio: 4, radii: [0.4, 0.8], nsamples: [16, 32], mlps: [[64, 64], [64, 64]]}
    fp: [[32, 32], [64, 64], [64, 64], [64, 64]]
    head: [32]
    dropout: 0.0
  metrics:
    angle_samples: 8
datamodule:
  num_points: 1024
  batch_size: 8
  num_workers: 0
  cache_views: true
  torch_threads: 1
trainer:
  max_epochs: 40
  max_time: "00:00:03:00"    # DD:HH:MM:SS; whichever of the two limits comes first
  log_every_n_steps: 1
