# @package _global_
# Tactile rollouts on real PartNet-Mobility objects, and the whole system end to end:
#   vitacman-demo experiment=rollouts_real      # reuses table_direction_real's and
#                                               # detector_real's stages (the same folder)
# The table_direction_real chain with detector_real's detector, then every movable front
# (door, drawer, lid) of the real held-out categories, each rolled out from every method's
# direction (the real-object nets, the estimator settings chosen on val) and from the truth
# rotated by 0, 15, ..., 90 deg, under Tac-Man, open loop and the oracle controller, gravity
# on; and end to end: each part again from the rendered view alone (the trained detector's
# boxes, region masks, pairing, the grasp on the paired handle, Ours' direction: rows
# e2e:vitacman), every failure blamed on its first failing link. Two shards merged into one
# table; the extra categories (box, kitchen pot) as their own stage (rollouts_real_extra).
# Results: docs/results/rollouts_real.md.
defaults:
  - detector_real

task_name: rollouts_real

demo:
  until: null
  rollout:
    enabled: true
    name: rollouts_real
    shards: 2
    end_to_end: true
    overrides:
      - eval.max_parts=null
      - eval.fronts_only=true
      - eval.categories=[dishwasher,door,oven,table]
      - eval.controllers=[tacman,open_loop,oracle]
      - eval.oracle_rotated_deg=[0,15,30,45,60,75,90]
      - eval.methods.oracle=null
      - eval.perception.methods=[vitacman]
      - eval.control.controllers.tacman.step=5.0e-4
      - eval.control.controllers.open_loop.step=5.0e-4
      - eval.control.controllers.oracle.step=5.0e-4
      - eval.progress=false
    variants:
      extra:
        - eval.categories=[box,kitchen_pot]
