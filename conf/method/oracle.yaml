# The Vi-TacMan estimator fed the ground-truth flow: the upper bound of the estimator itself.
defaults:
  - vitacman

name: oracle
flow_source: ground_truth
estimator:
  _target_: vitacman.direction.OracleEstimator
