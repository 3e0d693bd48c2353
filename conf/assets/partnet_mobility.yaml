# Real PartNet-Mobility objects (+ GAPartNet annotations), indexed by
#   vitacman-assets assets.source=partnet_mobility assets.partnet_dir=${assets.root}
source: partnet_mobility
root: ${oc.env:VITACMAN_PARTNET_DIR,${paths.data_dir}/partnet_mobility}
seed: ${seed}
index: ${paths.data_dir}/assets/partnet_mobility/seed_${assets.seed}/index.json
