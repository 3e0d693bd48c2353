# The ablation: the same estimator on the flow of a net trained without normal features.
defaults:
  - vitacman

name: no_normal
checkpoint: null          # vitacman-train model=flownet_no_normal (a list: an ensemble)
model: flownet_no_normal
