# @package assets.generator.oven
# Procedural oven: a bottom-hinged door over a cavity with a sliding tray; control panel, knobs,
# cooktop burners and a storage drawer as distractors or extra parts.
width: [0.5, 0.76]
depth: [0.55, 0.65]
height: [0.8, 0.95]
panel: [0.015, 0.03]
front_thickness: [0.04, 0.06]
feet_height: [0.01, 0.04]
control_height: [0.08, 0.14]
knobs: [2, 6]
cavity_fraction: [0.55, 0.7]     # of the height below the control panel
door_upper: [1.3, 1.57]
tray_extension: [0.5, 0.8]       # of the tray depth
drawer_probability: 0.5
drawer_extension: [0.6, 0.85]
cooktop_probability: 0.7
burners: [2, 4]
window_probability: 0.8
handles: {bar: 4, edge: 1}
