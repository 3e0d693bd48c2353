# @package assets.generator.table
# Procedural table: a top on four legs with an apron holding one to three drawers.
width: [0.8, 1.6]
depth: [0.5, 0.9]
height: [0.7, 0.78]
top_thickness: [0.02, 0.04]
overhang: [0.02, 0.08]
leg: [0.04, 0.08]
leg_shape: {box: 2, round: 1}
apron: [0.015, 0.025]            # apron board thickness
apron_height: [0.1, 0.16]
drawers: [1, 3]
drawer_depth: [0.6, 0.9]         # of the table depth
front_thickness: [0.015, 0.022]
drawer_extension: [0.6, 0.9]
shelf_probability: 0.3
handles: {knob: 2, bar: 2, edge: 1}
