# FlowBot3D's rule: the predicted flow at the point of largest flow, moved to the grasp point.
name: flowbot3d
flow_source: network
checkpoint: null          # vitacman-train model=flowbot3d
estimator:
  _target_: vitacman.direction.FlowBot3DEstimator
  min_flow: 1.0e-9
