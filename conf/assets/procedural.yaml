# Objects written by `vitacman-assets` (procedural generator), as read by vitacman-build.
source: procedural
seed: ${seed}
index: ${paths.data_dir}/assets/procedural/seed_${assets.seed}/index.json
