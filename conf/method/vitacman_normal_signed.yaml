# A variant of Vi-TacMan, reported beside it and never in its place: the same net, checkpoint,
# points and neighbourhood (k, also when chosen on val), and d* turned round when it points
# against the part's mean surface normal (VitacmanEstimator's sign_from: normals): a front
# opens on the side its face looks to. It has no setting of its own to tune.
defaults:
  - vitacman

name: vitacman_normal_signed
checkpoint: ${eval.methods.vitacman.checkpoint}
num_points: ${eval.methods.vitacman.num_points}
passes: ${eval.methods.vitacman.passes}
estimator:
  k: ${eval.methods.vitacman.estimator.k}
  max_samples: ${eval.methods.vitacman.estimator.max_samples}
  sign_from: normals
