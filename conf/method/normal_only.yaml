# Learning-free baseline: the Fréchet mean of the movable region's surface normals.
name: normal_only
estimator:
  _target_: vitacman.direction.NormalOnlyEstimator
