# The capture front half of vitacman-infer (vitacman.capture), in infer.yaml's defaults:
#   vitacman-infer capture.color=c.png capture.depth=d.png capture.camera=CameraParam.ini
color: ???              # colour image, PNG or JPG (8-bit)
depth: ???              # depth image, 16-bit PNG in millimetres (0 = no measurement)
camera: ???             # Orbbec .ini export or plain JSON intrinsics (vitacman.capture.orbbec)
ground_truth: null      # a synthetic capture's ground_truth.json (detector/mask=ground_truth, oracle)
edge_threshold: 0.03    # drop pixels whose 3x3 (max - min) / depth exceeds this (0 = keep all)
normal_edge_threshold: 0.05
normal_grid: depth      # depth: normals where the depth was measured, carried to colour pixels
                        # (less noise on a colour grid finer than the depth grid); color: from
                        # the registered (or refined) depth at colour resolution
normal_window: 5        # depth grid: depth averaged over 5x5 depth pixels first (1 cm at 1 m on
                        # a Femto Bolt: below a handle's width, above the mm steps); 1 = none
max_footprint: 4        # registration: colour pixels a side one depth pixel may fill
footprint_scale: 1.2    # registration: growth of a depth pixel's footprint (no cracks)
depth_refiner: none     # none | depth_anything_v2
refiner:
  checkpoint: null      # depth_anything_v2: the released file (depth_anything_v2_vitl.pth)
  device: cpu
  model:                # its layout (the Vi-TacMan README's) and input size
    encoder: vitl       # vits | vitb | vitl
    features: 256
    out_channels: [256, 512, 1024, 1024]
    input_size: 518     # the shorter side is resized to at least this (multiples of 14)
  iterations: 500       # RANSAC hypotheses
  threshold: null       # RANSAC inlier band in sensor disparity (1/m); null = 2% of the median
  seed: 0
