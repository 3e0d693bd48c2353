# @package assets.generator.storage_furniture
# Procedural storage furniture: a carcass in rows of drawers, doors, sliding doors or open shelves.
width: [0.4, 1.2]
depth: [0.35, 0.6]
height: [0.45, 1.8]
panel: [0.015, 0.025]
front_thickness: [0.015, 0.025]
base: {plinth: 2, feet: 1, none: 1}
base_height: [0.04, 0.12]
rows: [1, 4]
row_min_height: 0.14
# flap_door (a drop-front or lift-up door) is off here, so that existing seeds keep their
# objects; assets/storage_furniture=varied turns it on
row: {drawer: 3, single_door: 2, double_door: 2, sliding_doors: 0.5, open: 1, flap_door: 0}
drawers_per_row: [1, 3]
inset_drawer_probability: 0      # of an object's drawer fronts sitting inside the opening (0: over it)
drawer_min_width: 0.25
shelves: [0, 2]                  # shelves behind a door row or in an open row
hinge_side: {left: 1, right: 1}
handles: {bar: 3, knob: 2, edge: 1}
door_upper: [1.4, 2.0]
flap_hinge: {bottom: 1, top: 1}  # a flap door's hinge edge: drop-front or lift-up
flap_upper: [1.2, 1.57]
drawer_extension: [0.6, 0.9]     # of the drawer depth
sliding_overlap: [0.02, 0.05]
