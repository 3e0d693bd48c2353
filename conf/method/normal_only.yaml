# Learning-free baseline: the Fréchet mean of the movable region's surface normals.
name: normal_only
flow_source: null
estimator:
  _target_: vitacman.direction.NormalOnlyEstimator
