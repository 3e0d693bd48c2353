# One GPU workstation.
defaults:
  - default

accelerator: gpu
devices: 1
precision: 32-true
