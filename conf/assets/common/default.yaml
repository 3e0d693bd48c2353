# @package assets.generator.common
# Ranges shared by every category of the procedural generator. Units: metres, radians.
# [low, high] floats: uniform; {name: weight}: a categorical choice; *_probability: Bernoulli.
gap: [0.002, 0.004]              # clearance around every moving part
flip_axis_probability: 0.5       # write a joint with its axis negated and limits [-upper, 0]
hinge_depth: [0.0, 1.0]          # hinge line across a door's thickness: 0 inner face, 1 outer face
handles:
  inset: [0.03, 0.07]            # distance from a door's free edge to its handle
  position: [0.3, 0.7]           # handle position along that edge (fraction)
  bar: {length: [0.08, 0.30], thickness: [0.010, 0.022], standoff: [0.025, 0.045]}
  knob: {radius: [0.012, 0.022], length: [0.012, 0.025], stem_radius: [0.005, 0.008], standoff: [0.01, 0.025]}
  edge: {length: [0.06, 0.25], thickness: [0.008, 0.015], depth: [0.012, 0.025]}
  lever: {length: [0.10, 0.15], thickness: [0.014, 0.020], standoff: [0.045, 0.065], rose_radius: [0.022, 0.032]}
colors:                          # one palette entry per material and object, each channel +-jitter
  jitter: 0.04
  body: [[0.93, 0.93, 0.91], [0.72, 0.72, 0.72], [0.16, 0.16, 0.17], [0.55, 0.39, 0.24], [0.78, 0.66, 0.5]]
  front: [[0.95, 0.95, 0.94], [0.62, 0.64, 0.66], [0.2, 0.2, 0.22], [0.5, 0.34, 0.2], [0.36, 0.45, 0.55]]
  handle: [[0.82, 0.82, 0.84], [0.1, 0.1, 0.1], [0.62, 0.5, 0.3]]
  dark: [[0.05, 0.05, 0.06], [0.12, 0.13, 0.15]]
  metal: [[0.7, 0.71, 0.73], [0.55, 0.56, 0.58]]
