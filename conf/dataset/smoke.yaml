# A few views of one object per category: seconds to minutes on 2 cores; the test default.
name: smoke
root: ${paths.data_dir}/datasets/${dataset.name}_${assets.source}_seed${seed}
assets_index: ${assets.index}
views_per_object: 2
n_shards: 2
max_objects_per_split_category: 1
splits: [train, val, test]
allow_failed_objects: false # true: a build whose objects fail keeps the rest (the manifest lists them)
# joints from closed to at most partial_max of their range open: the task opens them, and
# the opening direction (towards the farther limit) is then always away from closed
joint_mode: partial         # partial | uniform (whole range) | closed
partial_max: 0.5
azimuth_deg: [-60.0, 60.0]
elevation_deg: [5.0, 45.0]
distance: [1.1, 1.8]        # multiples of the object's bounding-box diagonal
lookat_jitter: 0.05         # m
# null, or per split the camera keys that replace the four above for that split's objects:
# dataset.split_cameras='{train:{azimuth_deg:[-80,80],elevation_deg:[0,60]}}': training views
# from wider angles, val and test views unchanged (each object's views are seeded by its id)
split_cameras: null
# the part classes whose parts (and handles) are the COCO export's instances, e.g. the
# direction protocol's fronts [hinge_door, slider_drawer, hinge_lid, slider_lid]: knobs,
# buttons, trays and shelves out of the movable class; null: every movable part
coco_movable: null
ambient: [0.2, 0.5]
light_intensity: [0.5, 1.2]
randomize_materials: true
max_points: 8192
min_visible_points: 100
flow_delta_revolute: 0.02   # rad: the oracle's chord-vs-tangent gap is half of it
flow_delta_prismatic: 0.02  # m
