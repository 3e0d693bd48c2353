# @package _global_
# experiment=flownet_smoke with every layer twice as wide (set abstraction, feature
# propagation, head): the network-width lever of docs/results/direction_cpu.md. Still 1024
# points and one torch thread; the demo's chains take it as demo.train.experiment.
#   vitacman-train experiment=flownet_smoke_wide datamodule.dataset=<a vitacman-build root>
defaults:
  - flownet_smoke

model:
  net:
    sa:
      - {npoint_ratio: 4, radii: [0.05, 0.1], nsamples: [16, 32], mlps: [[32, 32], [32, 32]]}
      - {npoint_ratio: 4, radii: [0.1, 0.2], nsamples: [16, 32], mlps: [[64, 64], [64, 64]]}
      - {npoint_ratio: 4, radii: [0.2, 0.4], nsamples: [16, 32], mlps: [[128, 128], [128, 128]]}
      - {npoint_ratio: 4, radii: [0.4, 0.8], nsamples: [16, 32], mlps: [[128, 128], [128, 128]]}
    fp: [[64, 64], [128, 128], [128, 128], [128, 128]]
    head: [64]
