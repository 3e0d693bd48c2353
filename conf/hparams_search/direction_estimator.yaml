# @package _global_
# Vi-TacMan's estimator settings chosen on the training categories' val views (Optuna):
#   vitacman-eval -m hparams_search=direction_estimator eval.dataset=<build>/manifest.json \
#       eval.methods.vitacman.checkpoint=<train run>/checkpoints/best.ckpt
# Each trial scores one setting on the val split and returns the method's main-table mean (a
# failure counts eval.failure_deg); the sweep folder keeps optimization_results.yaml (the
# winner) and study.md (every trial). Apply the winner to the held-out test split, once:
#   vitacman-eval eval.hparams_from=[<sweep dir>/optimization_results.yaml] ...
# The other searched method: hparams_search=direction_estimator_no_normal. A wider search:
#   ... hydra/sweeper/sampler=tpe hydra.sweeper.n_trials=30 \
#       "eval.methods.vitacman.estimator.k=int(interval(8,1024))"
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: grid

task_name: hparams_search
eval:
  split: val               # never test: eval.hparams_from refuses a study run on another split
  only_main: true          # the objective reads the main table alone
  objective: vitacman
  methods:                 # the searched method and Normal-only (cheap, for context) run
    flowbot3d: null
    no_normal: null
    vitacman: {memoize: true}  # the net's predictions are reused by every trial
    oracle: null

hydra:
  sweeper:
    direction: minimize
    study_name: ${eval.objective}_estimator
    n_trials: 20           # the grid sampler runs each combination once (7 here)
    n_jobs: 1
    params:
      eval.methods.vitacman.estimator.k: choice(8, 16, 32, 64, 128, 256, 512)
