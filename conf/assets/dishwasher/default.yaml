# @package assets.generator.dishwasher
# Procedural dishwasher: a bottom-hinged door over a tub with one or two sliding racks.
width: [0.45, 0.6]
depth: [0.55, 0.62]
height: [0.8, 0.87]
panel: [0.01, 0.02]
front_thickness: [0.04, 0.07]
kickplate_height: [0.08, 0.12]
door_upper: [1.4, 1.6]
racks: [1, 2]
rack_height: [0.08, 0.16]
rack_extension: [0.5, 0.85]      # of the rack depth
wire: [0.004, 0.007]
control_strip_probability: 0.7
handles: {bar: 2, edge: 1}
