# @package _global_
# The part detector on real PartNet-Mobility objects, one command (vitacman-demo's chain, cut
# after its detection stage):
#   vitacman-demo experiment=detector_real                 # views, training, held-out mAP
#   vitacman-demo experiment=detector_real_procedural      # the same test, procedural training
#   vitacman-demo experiment=detector_real_both            # ... both together
# Stages (in table_direction_real's folder: its assets are shared, and experiment=rollouts_real
# rolls out with this detector): the real objects indexed as table_direction_real has them
# (the paper's split; handles from PartNet's hierarchy), rendered for the detector with more
# views of a training object than the direction set has (60 against 30; val and test 20, the
# extra categories in the test split), the movable class cut to the direction protocol's
# fronts (door, drawer, lid: knobs, buttons, trays and shelves are no instance, so a box on
# them is a false positive), detector_cpu's model trained from scratch on the real training
# objects (14 epochs, at most 1 h 58 min, the best val mAP kept; resumable), then COCO mAP
# on the paper's four held-out categories in the paper's columns (mAP, AP50, AP75, AP S/M/L,
# per class and per category).
# Results: docs/results/detector_real.md.
defaults:
  - table_direction_real

task_name: detector_real

demo:
  until: detection
  detector:
    enabled: true
    data: own
    experiment: detector_cpu
    dataset_overrides: [dataset=small, dataset.views_per_object=20, dataset.max_points=2048,
                        "dataset.split_cameras={train: {views_per_object: 60}}",
                        "dataset.coco_movable=[hinge_door,slider_drawer,hinge_lid,slider_lid]"]
    overrides: [trainer.max_epochs=14, "trainer.max_time=00:01:58:00"]
    eval_overrides: [eval.progress=false, "eval.categories=[dishwasher,door,oven,table]"]
