# Where things live. root_dir is the repository (the folder holding conf/), whatever the cwd.
root_dir: ${vitacman.root:}
data_dir: ${paths.root_dir}/data
output_dir: ${paths.root_dir}/outputs
# the Hydra run directory of the current job (plots, tables, checkpoints land here)
run_dir: ${hydra:runtime.output_dir}
