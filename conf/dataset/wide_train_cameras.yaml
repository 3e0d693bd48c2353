# The demo's scale (dataset=small) with the training split's views from wider angles: azimuth
# +-80 deg around the front and elevation 0-60 deg, against +-60 and 5-45 for val and test,
# which stay the same views (each object's views are seeded by its id). The camera lever of
# docs/results/direction_cpu.md.
defaults:
  - small

name: small_wide_train_cameras
split_cameras:
  train:
    azimuth_deg: [-80.0, 80.0]
    elevation_deg: [0.0, 60.0]
