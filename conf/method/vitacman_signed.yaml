# A variant of Vi-TacMan, reported beside it and never in its place: the same net, checkpoint,
# points and neighbourhood (k, also when chosen on val), and d* turned round when it points
# against the part's mean predicted flow (VitacmanEstimator's sign_from: mean_flow). It has no
# setting of its own to tune.
defaults:
  - vitacman

name: vitacman_signed
checkpoint: ${eval.methods.vitacman.checkpoint}
num_points: ${eval.methods.vitacman.num_points}
passes: ${eval.methods.vitacman.passes}
estimator:
  k: ${eval.methods.vitacman.estimator.k}
  max_samples: ${eval.methods.vitacman.estimator.max_samples}
  sign_from: mean_flow
