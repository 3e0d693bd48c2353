"""Articulated object assets: ObjectModel, the PartNet-Mobility / GAPartNet loader, the
procedural generator of the paper's eight categories, and the object index with its split."""

from vitacman.assets.categories import CATEGORIES, PARTNET_CATEGORIES
from vitacman.assets.errors import AssetError, UnknownCategoryError
from vitacman.assets.loader import load_object
from vitacman.assets.model import HoldablePart, MovablePart, ObjectModel

__all__ = [
    "CATEGORIES",
    "PARTNET_CATEGORIES",
    "AssetError",
    "HoldablePart",
    "MovablePart",
    "ObjectModel",
    "UnknownCategoryError",
    "load_object",
]
