# @package assets.generator.storage_furniture
# The default storage furniture with flap doors as well: rows whose door is hinged at its bottom
# edge (drop-front, the handle on top) or at its top edge (lift-up, the handle below), as in
# bureaus and wall cabinets. Select with `assets/storage_furniture=varied`.
defaults:
  - default
  - _self_

row: {drawer: 3, single_door: 2, double_door: 2, sliding_doors: 0.5, open: 1, flap_door: 2}
