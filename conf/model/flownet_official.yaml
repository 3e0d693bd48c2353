# The authors' released flow net (PartFlowNet, leiyaocui/Vi-TacMan, Apache-2.0), layout for
# layout: its 211 tensors by name and shape (../shared/reference/official_partflownet_keys.json),
# and the conventions of its pytorch3d ops (models/pointnet2.py, `official`), so that their
# checkpoint loads and computes what it was trained to:
#   vitacman-eval eval.methods.vitacman.model=flownet_official \
#       eval.methods.vitacman.checkpoint=<their .pth> eval.methods.vitacman.num_points=4096
# It trains too (vitacman-train model=flownet_official), on metric flow like model=flownet.
# Self-contained (no defaults list): a checkpoint that records no config is read with this file.
name: flownet_official
kind: vitacman
net:
  official: true
  in_features: [mask, normals]
  sa:                      # the same four MSG levels as model=flownet
    - {npoint_ratio: 4, radii: [0.05, 0.1], nsamples: [16, 32], mlps: [[16, 16, 32], [32, 32, 64]]}
    - {npoint_ratio: 4, radii: [0.1, 0.2], nsamples: [16, 32], mlps: [[64, 64, 128], [64, 96, 128]]}
    - {npoint_ratio: 4, radii: [0.2, 0.4], nsamples: [16, 32], mlps: [[128, 196, 256], [128, 196, 256]]}
    - {npoint_ratio: 4, radii: [0.4, 0.8], nsamples: [16, 32], mlps: [[256, 256, 512], [256, 384, 512]]}
  fp: [[128, 128, 128], [256, 128], [256, 256], [256, 256]]   # output widths of fp1..fp4
  head: [128, 128]         # mlp_out: two conv-bn-relu layers, then 3 channels without bias
  output_scale: 1.0        # their net outputs metres
  mask_output: false       # their flow is not masked
loss:
  eps: 1.0e-3
optim:
  lr: 1.0e-3
  weight_decay: 1.0e-2
  scheduler: null
metrics:
  angle_samples: 16
  estimator:
    vitacman: {k: 16, max_samples: 256, seed: "${seed}"}
    flowbot3d: {min_flow: 1.0e-9}
