# The Vi-TacMan estimator fed the ground-truth flow: the upper bound of the estimator itself.
defaults:
  - vitacman

name: oracle
estimator:
  _target_: vitacman.direction.OracleEstimator
