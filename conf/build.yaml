# Primary config of vitacman-build: render the objects of an asset index into a dataset.
#   vitacman-assets && vitacman-build                       the smoke set (seconds to minutes)
#   vitacman-build dataset=small                            the demo's scale
#   vitacman-build -m dataset=paper render=rt shard='range(64)' hydra/launcher=submitit_slurm
defaults:
  - paths: default
  - hydra: default
  - assets: procedural
  - dataset: smoke
  - render: raster
  - _self_
  - experiment: null

task_name: build
seed: 0
shard: null       # null: every shard in this process, then the merge; i: only shard i
progress: true
