# The mask stage (vitacman.perception.masks): detection boxes -> part masks.
# auto: SAM2 with box prompts when sam2.checkpoint is set (and transformers imports), else the
# depth- and colour-consistent region inside each box (no learned weights).
name: auto
sam2:
  checkpoint: null      # the released SAM2.1 file, e.g. /models/sam2.1_hiera_large.pt
  size: large           # its trunk: tiny | small | base_plus | large
  device: cpu
  max_hole_area: null   # fill holes up to this many pixels (null = all)
region:
  depth_tolerance: 0.01 # neighbours link when their depths differ by < 1% ...
  color_tolerance: 12.0 # ... and their CIELAB colours by < this
  seed_fraction: 0.3    # the box's central 30% picks the part's region
  plane_tolerance: 0.015 # metres: cut to the plane fitted to the centre (null = no cut)
  fill_holes: true
  max_hole_area: null
