# Log the learning rate of every optimiser step to the configured logger.
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
