# @package _global_
# Tactile rollouts at CPU scale: how coarse may the visual direction be when touch executes it?
#   vitacman-demo experiment=rollouts_cpu          # reuses the table_direction_cpu stages
# The table_direction_cpu chain (its stages are reused where they ran: the same folder and
# commands), then every movable part of the held-out categories (78 on seed 0's objects), each
# rolled out from every method's direction (the CPU-scale checkpoints and
# the estimator settings chosen on val) and from the truth rotated by 0, 15, ..., 90 deg, under
# Tac-Man, open loop and the oracle controller; gravity on (drop-down doors counterbalanced), in
# two shards merged into one table; the same with gravity off and with drop-down doors on a
# linear closing spring; and the PartNet-Mobility object(s). Results and times:
# docs/results/rollouts_cpu.md.
defaults:
  - table_direction_cpu

task_name: rollouts_cpu

demo:
  rollout:
    name: rollouts_cpu
    shards: 2
    partnet: true
    overrides:
      - eval.max_parts=null                          # the whole held-out split
      - eval.controllers=[tacman,open_loop,oracle]
      - eval.oracle_rotated_deg=[0,15,30,45,60,75,90]
      - eval.methods.oracle=null                     # = oracle_rotated_0
      - eval.control.controllers.tacman.step=5.0e-4  # the top of Tac-Man's 0.1-0.5 mm range
      - eval.control.controllers.open_loop.step=5.0e-4
      - eval.control.controllers.oracle.step=5.0e-4
      - eval.progress=false
    variants:
      no_gravity:
        - eval.control.physics.gravity=false
      linear_spring:                                 # drop-down doors on a linear spring that
        - eval.control.physics.balance=linear        #  resists more the farther they open
