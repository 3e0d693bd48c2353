# Ground-truth detections of a synthetic capture (its rendered part-id images):
#   vitacman-infer detector=ground_truth capture.ground_truth=<capture>/ground_truth.json ...
name: ground_truth
min_pixels: 20        # instances smaller than this are not reported
