# The demo's scale: every object of the index (vitacman-assets assets.per_category=8 gives
# 64 objects), 40 views each: ~2,500 views, ~15 min raster on 2 cores with 2 shards.
defaults:
  - smoke

name: small
views_per_object: 40
n_shards: 4
max_objects_per_split_category: null
max_points: 16384
min_visible_points: 200
