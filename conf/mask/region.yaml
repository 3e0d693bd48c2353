# The depth- and colour-consistent region inside each box, never SAM2.
defaults:
  - auto

name: region
