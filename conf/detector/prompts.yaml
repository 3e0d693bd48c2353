# Boxes drawn by hand instead of a trained detector (no weights needed):
#   vitacman-infer detector=prompts detector.prompts=boxes.json capture.color=... ...
# boxes.json: the COCO results format, [{"bbox": [x, y, w, h], "category_id": 1 | 2,
# "score": 1.0}, ...] (1 = holdable, 2 = movable), in pixels of the colour image as the sensor
# wrote it. From LabelMe: python -m vitacman.perception.prompts capture.json > boxes.json
name: prompts
prompts: null
