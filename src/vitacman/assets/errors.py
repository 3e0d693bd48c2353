"""The errors raised on bad asset input; each names the offending file."""

from __future__ import annotations

from pathlib import Path


class AssetError(ValueError):
    """An object folder or one of its files is missing, malformed or inconsistent."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class UnknownCategoryError(AssetError):
    """The object's `model_cat` is not one of the eight categories the platform knows."""
