# SAM2 with box prompts; an error when the package or mask.sam2.checkpoint is missing.
defaults:
  - auto

name: sam2
