# Stop when the monitored validation metric has not improved for `patience` epochs.
early_stopping:
  _target_: lightning.pytorch.callbacks.EarlyStopping
  monitor: ${checkpoint.monitor}
  mode: ${checkpoint.mode}
  patience: 10
  min_delta: 0.0
  stopping_threshold: null   # stop at once when the metric is better than this
