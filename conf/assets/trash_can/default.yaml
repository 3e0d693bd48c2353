# @package assets.generator.trash_can
# Procedural trash can: a round or square bin with a lid hinged at the back.
shape: {box: 1, round: 1}
width: [0.24, 0.45]              # the diameter of a round bin
depth: [0.24, 0.45]
height: [0.35, 0.8]
wall: [0.004, 0.01]
lid_thickness: [0.01, 0.03]
lid_overhang: [0.0, 0.015]
lid_upper: [1.2, 1.9]
hinge_depth: [0.0, 0.5]
handles: {edge: 2, bar: 1, knob: 1}
pedal_probability: 0.5
inner_bin_probability: 0.5
