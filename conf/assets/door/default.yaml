# @package assets.generator.door
# Procedural room door: a leaf hinged in a frame (with or without wall), pulled or pushed open.
width: [0.7, 1.0]                # of the leaf
height: [1.9, 2.2]
thickness: [0.035, 0.05]
frame_width: [0.05, 0.12]
frame_depth: [0.1, 0.2]
floor_gap: [0.005, 0.015]
swing: {pull: 1, push: 1}
hinge_side: {left: 1, right: 1}
hinge_depth: [0.95, 1.0]         # the hinge sits on the face the door swings towards
door_upper: [1.3, 1.9]
handles: {lever: 3, knob: 2, bar: 1}
handle_height: [0.9, 1.1]        # above the floor
handle_inset: [0.055, 0.075]
lever_joint_probability: 0.5
lever_upper: [0.6, 0.9]
both_sides_probability: 0.7
wall_probability: 0.5
wall_width: [0.2, 0.6]
