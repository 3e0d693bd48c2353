# FlowBot3D's rule: the predicted flow at the point of largest flow, moved to the grasp point.
name: flowbot3d
flow_source: network
checkpoint: null          # the trained net: outputs/train/.../best.ckpt (a list: an ensemble)
model: flowbot3d          # the checkpoint must hold this model
num_points: null          # points per network pass; null: the density the checkpoint was
                          # trained at (8192 where it records none)
seed: ${seed}             # deals the view's points into passes
passes: 1                 # deals averaged per point (test-time averaging; 1: one deal)
memoize: false            # keep predictions in memory for later runs in this process (studies)
estimator:
  _target_: vitacman.direction.FlowBot3DEstimator
  min_flow: 1.0e-9
