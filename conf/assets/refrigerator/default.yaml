# @package assets.generator.refrigerator
# Procedural refrigerator: one or two doors (stacked or side by side) or a door and a freezer drawer.
width: [0.55, 0.9]
depth: [0.6, 0.78]
height: [1.4, 1.95]
panel: [0.03, 0.05]
front_thickness: [0.04, 0.07]
base_height: [0.02, 0.06]
layout: {single: 2, top_freezer: 2, bottom_freezer: 2, side_by_side: 1, bottom_drawer: 1}
freezer_fraction: [0.25, 0.4]    # of the height (stacked) or the width (side by side)
shelves: [2, 4]
hinge_side: {left: 1, right: 1}
handles: {bar: 4, edge: 1}
handle_length: [0.2, 0.55]
door_upper: [1.4, 2.0]
drawer_extension: [0.5, 0.8]
