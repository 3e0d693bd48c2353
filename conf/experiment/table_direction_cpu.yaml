# @package _global_
# The paper's direction table at CPU scale, one command (vitacman-demo's stage chain):
#   vitacman-demo experiment=table_direction_cpu                 # one seed
#   vitacman-demo -m experiment=table_direction_cpu seed=0,1,2   # seeds, then aggregate.md
# Stages: 80 procedural objects (10 per category, paper split; the storage furniture with flap
# doors, hinged at their bottom or top edge: a lever kept on val), 20 views each, the three nets
# trained 40 epochs each (a fixed amount of work, so a loaded machine trains slower, not less:
# 17-21 min a net alone on 2 cores with averaged weights; 40 epochs: a lever kept on val),
# the estimators' neighbourhood chosen on the training categories' validation views,
# then the held-out categories scored once under the main protocol, each net's flow averaged
# over 8 deals of the points (the held-out stage 8 min). A seed alone on this 2-core machine,
# timed whole: 44.4 min (84910b4, 2026-12-25, a fresh checkout, every stage from scratch;
# 102.1 min at e1cf40f before the speed work, with the same results).
# Every stage resumes after a kill (vitacman.demo.stages). The recipe and its measurements:
# docs/results/direction_cpu.md.
task_name: table_direction_cpu

demo:
  root: ${paths.output_dir}/table_direction_cpu/seed${seed}
  jobs: 2                      # two stages at once, one core each: the trainings (one thread
                               # each) two by two, a study beside the last training, the tables
                               # side by side; the same results as one at a time
  assets:
    per_category: 10
    overrides: ["assets/storage_furniture=varied"]
  dataset:
    overrides: [dataset=small, dataset.views_per_object=20]
  train:
    # averaged weights with batch-norm statistics measured on them (a lever kept on val)
    overrides: [trainer.max_time=null, trainer.max_epochs=40, callbacks=ema]
    # each net's flow averaged over 8 deals of the view's points (eval.methods.<m>.passes),
    # for every learned method: chosen on val by each of the three (a lever kept on val)
    passes: 8
  # every view scored on 4096 of its points (seeded; the same for every method): the test
  # split's 800 views at 16384 points would take hours of network passes and local fits
  select:
    overrides: [eval.max_points=4096, eval.progress=false]
  # Ours' two sign variants beside it on val and on the held-out table, never in its place
  # (the same net, flow and k; docs/results/direction_cpu.md, issue #49): d* turned round
  # against the mean predicted flow (vitacman_signed) or the mean surface normal
  # (vitacman_normal_signed); demo.until=direction_val decides a lever on val
  direction_val:
    enabled: true
    overrides: [eval.diagnose_flow=true, eval.max_points=4096, eval.progress=false,
                "+method@eval.methods.vitacman_signed=vitacman_signed",
                "+method@eval.methods.vitacman_normal_signed=vitacman_normal_signed"]
  direction:
    overrides: [eval.diagnose_flow=true, eval.max_points=4096,
                "+method@eval.methods.vitacman_signed=vitacman_signed",
                "+method@eval.methods.vitacman_normal_signed=vitacman_normal_signed"]
    shards: 2                  # its two halves side by side, merged into one table
  partnet:
    overrides: [eval.diagnose_flow=true, eval.max_points=4096]
