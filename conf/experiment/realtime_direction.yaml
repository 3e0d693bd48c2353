# @package _global_
# Direction estimation inside one 50 Hz control tick on a laptop CPU: 1024 transform samples
# instead of one per movable point (see `make bench` for the measured times).
#   vitacman-eval experiment=realtime_direction
eval:
  methods:
    vitacman:
      estimator:
        max_samples: 1024
    no_normal:
      estimator:
        max_samples: 1024
    oracle:
      estimator:
        max_samples: 1024
