# What eval=compare reads of a chain's run, kept small (vitacman.eval.keep): each stage's
# per_sample.csv (a study's: study.json and its chosen trial's), gzip-compressed, under dest:
#   vitacman-eval eval=keep eval.run=outputs/recipe/table_direction_cpu \
#     eval.dest=docs/results/runs/table_direction_cpu_8a3130c
# then a later lever pairs with it: eval=compare eval.baseline=<that dest> eval.candidate=...
name: keep
run: null             # a run folder: the parent of its seed<N>/ folders (vitacman-demo's)
dest: null            # where the kept tree goes (same relative paths)
seeds: [0, 1, 2]
stages: [direction, select_vitacman, select_no_normal]
