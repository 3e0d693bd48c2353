# Paired comparison of two runs of one chain, a lever against its baseline (vitacman.eval.compare):
#   vitacman-eval eval=compare eval.baseline=outputs/varied/table_direction_cpu \
#     eval.candidate=outputs/cosine_full/table_direction_cpu                    # held-out table
#   ... eval.stage=select_vitacman            # val: each study's chosen trial
#   ... eval.categories=[microwave]           # only these categories' samples
# Writes compare.md, compare.json and compare.png in the run folder.
name: compare
baseline: null        # a run folder: the parent of its seed<N>/ folders (vitacman-demo's)
candidate: null
seeds: [0, 1, 2]
stage: direction      # direction: the held-out table | select_<method>: the val study
methods: [vitacman]   # per_sample.csv columns <grasp>:<method>
categories: null      # null: every category
grasp: centroid       # centroid | handle
failure_deg: 90.0     # what a failed estimate counts, as in the studies' objective
