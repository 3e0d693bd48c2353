# The detector with a ViT-L/16 backbone (1024 wide, 24 blocks, 16 heads).
defaults:
  - detector
  - _self_

name: detector_large
net:
  backbone:
    size: large
