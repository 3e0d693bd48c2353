# Lightning callbacks beside the checkpoints (always on: `checkpoint` in conf/train.yaml writes
# best.ckpt and last.ckpt). The default adds none; pick others with callbacks=<name>, e.g.
#   vitacman-train ... callbacks=early_stopping callbacks.early_stopping.patience=5
#   vitacman-train ... callbacks=all
# or add one: +callbacks.<name>={_target_: lightning.pytorch.callbacks.<Class>, ...}
