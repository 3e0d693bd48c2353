# Parallel-jaw gripper and grasp-selection settings (vitacman.perception.grasp). Metres, degrees.
# Gripper frame: z = approach (into the surface), y = closing axis, x = y cross z, origin
# midway between the fingertips. Compose with `+gripper=default` (or list it in defaults).
finger_length: 0.05          # fingertip to palm, along z
finger_thickness: 0.012      # along the closing axis y
finger_height: 0.025         # along x
max_opening: 0.085           # largest distance between the fingers' inner faces
palm_height: 0.04            # along x
palm_depth: 0.03             # along z, behind the fingers
palm_width: null             # along y; null = max_opening + 2 finger_thickness
approach_depth: 0.02         # nominal insertion of the fingertips past the grasp point g
min_depth: 0.0               # shallowest insertion tried when backing off from the surface
depth_step: 0.002            # back-off step
rotation_step_deg: 5.0       # rotations about the approach axis, sampled over 180 degrees
margin: 0.003                # collision clearance around every gripper box ...
spacing_margin: 1.0          # ... plus this times the handle's point spacing (sparse clouds)
width_tolerance: 0.002       # widths this close to the smallest tie; home pose decides
width_resolution: 1.0e-4     # bisection stops at this bracket
normal_radius: 0.06          # surface normals this close to the handle give the approach
min_surface_normals: 10      # fewer there -> the nearest this many
min_enclosed_points: 3       # handle points that must lie between the fingers
contact_depth: 0.001         # ... and at least this far behind the fingertips (held by the pads,
                             #  not grazed at the handle's front)
weight_by_facing: true       # weight the holdable centroid by max(0, -n . approach)
snap_to_handle: true         # move g along the approach onto the handle's surface
mode_window_deg: 20.0        # mean-shift window of the surface-normal modes (approach axes)
max_approaches: 3            # modes tried as approach axes, most supported first
min_mode_fraction: 0.01      # a mode needs this fraction of the surface normals ...
min_mode_normals: 5          # ... and this many
# the robot's home orientation of the gripper in camera frame (R_cam_home, rows):
# identity = approach along the camera's z, closing along the image's vertical
home_orientation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
