# @package _global_
# One epoch with Lightning's simple profiler: where the time goes, printed at the end.
defaults:
  - default

trainer:
  profiler: simple
