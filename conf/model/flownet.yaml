# The Vi-TacMan flow net: PointNet++ MSG (4 set-abstraction + 4 feature-propagation levels),
# input features [movable mask, normals x mask], per-point flow head. Published sizes.
name: flownet
kind: vitacman            # vitacman: paper's loss on metric flow | flowbot3d: normalised flow, MSE
net:
  in_features: [mask, normals]
  sa:                      # centroids: N/4, N/16, N/64, N/256 (npoint_ratio per level)
    - {npoint_ratio: 4, radii: [0.05, 0.1], nsamples: [16, 32], mlps: [[16, 16, 32], [32, 32, 64]]}
    - {npoint_ratio: 4, radii: [0.1, 0.2], nsamples: [16, 32], mlps: [[64, 64, 128], [64, 96, 128]]}
    - {npoint_ratio: 4, radii: [0.2, 0.4], nsamples: [16, 32], mlps: [[128, 196, 256], [128, 196, 256]]}
    - {npoint_ratio: 4, radii: [0.4, 0.8], nsamples: [16, 32], mlps: [[256, 256, 512], [256, 384, 512]]}
  fp: [[128, 128], [256, 256], [512, 512], [512, 512]]   # output widths of fp1, fp2, fp3, fp4
  head: [128]              # mlp_out hidden widths, then 3 channels
  dropout: 0.5
  output_scale: 0.01       # metres per output unit: the head predicts centimetres
  mask_output: true        # flow x movable mask: exactly zero off the part (the target is)
  crop_margin: null        # null: the net sees the scene (the paper); a number: only the points
                           # in the part's box grown by that many box diagonals (training and use)
loss:
  eps: 1.0e-3              # metres (L1): relative-term floor for zero-flow points; see models/losses.py
optim:
  lr: 1.0e-3
  weight_decay: 1.0e-2
  scheduler: null          # null | cosine
metrics:
  angle_samples: 16        # val samples per epoch whose direction angle error is computed
  estimator:               # parameters of the direction rule of each model kind
    vitacman: {k: 16, max_samples: 256, seed: "${seed}"}   # VitacmanEstimator
    flowbot3d: {min_flow: 1.0e-9}                          # FlowBot3DEstimator
