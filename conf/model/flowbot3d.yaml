# FlowBot3D's articulation-flow model (the baseline): the same PointNet++ layout with the
# movable mask as input, predicting flow normalised by its largest norm over the part, trained
# with the per-point squared error; its direction is the flow at the max-flow point.
defaults:
  - flownet
  - _self_

name: flowbot3d
kind: flowbot3d
net:
  in_features: [mask]
  output_scale: 1.0        # the target is unitless (largest norm 1)
