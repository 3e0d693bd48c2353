# @package assets.generator.microwave
# Procedural microwave: a box with a side-hinged door, a control panel, a turntable, feet.
width: [0.44, 0.60]
depth: [0.32, 0.45]
height: [0.26, 0.36]
panel: [0.008, 0.015]
front_thickness: [0.025, 0.045]
feet_height: [0.008, 0.02]
control_panel_probability: 0.8
control_panel_width: [0.2, 0.3]  # of the width
buttons: [2, 6]
turntable_probability: 0.8
hinge_side: {left: 4, right: 1}  # the control panel is on the other side
handles: {bar: 2, edge: 2}
door_upper: [1.4, 1.9]
window_probability: 0.8
