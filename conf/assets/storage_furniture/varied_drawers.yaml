# @package assets.generator.storage_furniture
# The varied storage furniture (flap doors) with the drawers of dressers and desks as well: up to
# six rows as low as 8 cm (thin drawers beside tall doors) and, on half of the objects, drawer
# fronts set inside the carcass opening, flush with its face (inset), instead of over it.
# Select with `assets/storage_furniture=varied_drawers`.
defaults:
  - varied
  - _self_

rows: [1, 6]
row_min_height: 0.08
inset_drawer_probability: 0.5
