# @package _global_
# The paper's direction table: 5,836 test samples of the held-out categories (dishwasher, door,
# oven, table) of the ray-traced PartNet-Mobility set (vitacman-build dataset=paper
# assets=partnet_mobility render=rt), with the flow nets trained by experiment=flownet_paper.
# The main table follows the paper's protocol (eval.protocol in conf/eval/direction.yaml):
# GAPartNet fronts with a visible handle, seen under 75 deg; the rest are stress sets.
eval:
  dataset: ${paths.data_dir}/datasets/paper_partnet_mobility_seed${seed}/manifest.json
  split: test
  reference: vitacman
  progress: true
