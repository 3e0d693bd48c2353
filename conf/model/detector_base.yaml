# The detector with a ViT-B/16 backbone (768 wide, 12 blocks, 12 heads).
defaults:
  - detector
  - _self_

name: detector_base
net:
  backbone:
    size: base
