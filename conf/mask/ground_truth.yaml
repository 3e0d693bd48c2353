# Ground-truth masks of a synthetic capture: each box takes the rendered instance it overlaps
# best (needs capture.ground_truth=<capture>/ground_truth.json).
name: ground_truth
