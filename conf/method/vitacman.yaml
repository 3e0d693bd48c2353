# Vi-TacMan: predicted flow -> local Kabsch fits (one per movable point) -> directions at the
# grasp point -> vMF fit -> Fréchet mean.
name: vitacman
flow_source: network      # network | ground_truth | null
checkpoint: null          # the trained net: outputs/train/.../best.ckpt (a list: an ensemble)
model: flownet            # the checkpoint must hold this model
num_points: null          # points per network pass; null: the density the checkpoint was
                          # trained at (8192 where it records none)
seed: ${seed}             # deals the view's points into passes
passes: 1                 # deals averaged per point (test-time averaging; 1: one deal)
memoize: false            # keep predictions in memory for later runs in this process (studies)
estimator:
  _target_: vitacman.direction.VitacmanEstimator
  k: 16                    # neighbours per local fit
  max_samples: null        # null: one transform sample per movable point
  seed: ${seed}            # draws the subsample when max_samples is set
  kappa_estimator: stein   # stein | mle
  mean_estimator: frechet  # frechet | mle
  min_flow: 1.0e-9         # metres; shorter flows count as no motion
