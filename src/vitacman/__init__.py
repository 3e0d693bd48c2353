"""vitacman: articulated object manipulation via vision and touch (Vi-TacMan)."""

__version__ = "0.1.0"
