# The paper's ablation: the same network without normal features (input = movable mask only).
defaults:
  - flownet
  - _self_

name: flownet_no_normal
net:
  in_features: [mask]
