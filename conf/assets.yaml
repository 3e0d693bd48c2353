# Primary config of vitacman-assets: procedural objects (or a PartNet-Mobility index) + split.
#   vitacman-assets assets.per_category=8 seed=1
#   vitacman-assets split=random
#   vitacman-assets assets.source=partnet_mobility assets.partnet_dir=/data/partnet_mobility
# Generator ranges: one group per category (conf/assets/<category>/), plus conf/assets/common.
defaults:
  - paths: default
  - hydra: default
  - split: paper
  - assets/common: default
  - assets/microwave: default
  - assets/refrigerator: default
  - assets/storage_furniture: default
  - assets/trash_can: default
  - assets/dishwasher: default
  - assets/door: default
  - assets/oven: default
  - assets/table: default
  - _self_
  - experiment: null

task_name: assets
seed: 0

assets:
  source: procedural             # procedural | partnet_mobility
  per_category: 4                # procedural objects per category
  categories: [microwave, refrigerator, storage_furniture, trash_can, dishwasher, door, oven, table]
  # objects (procedural) and index.json / index.csv go here
  output_dir: ${paths.data_dir}/assets/${assets.source}/seed_${seed}
  # read when source=partnet_mobility: one folder per object, as PartNet-Mobility ships them
  partnet_dir: ${oc.env:VITACMAN_PARTNET_DIR,${paths.data_dir}/partnet_mobility}
  # source=partnet_mobility: a category outside the eight (Box, KitchenPot) is indexed as an
  # extra, test-only category (its snake_case name, split test); false: skipped and listed
  extra_categories: true
  strict: false                  # true: a folder that cannot be read stops the index (else skipped, listed)
  progress: true                 # tqdm bar
