"""vitacman: articulated object manipulation via vision and touch (Vi-TacMan)."""

import os

# OpenMP threads that spin after each parallel region (the default) steal the cores from the
# k-d tree's threads and from lavapipe between torch operations: a 4096-point direction estimate
# took ~40% longer. Sleeping waiters cost nothing measurable here. Set before torch loads; an
# explicit OMP_WAIT_POLICY in the environment wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
