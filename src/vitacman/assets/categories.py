"""The paper's eight object categories and their PartNet-Mobility `model_cat` names."""

from __future__ import annotations

import re
from pathlib import Path

from vitacman.assets.errors import UnknownCategoryError

#: PartNet-Mobility `model_cat` (meta.json) -> the platform's category name.
PARTNET_CATEGORIES: dict[str, str] = {
    "Microwave": "microwave",
    "Refrigerator": "refrigerator",
    "StorageFurniture": "storage_furniture",
    "TrashCan": "trash_can",
    "Dishwasher": "dishwasher",
    "Door": "door",
    "Oven": "oven",
    "Table": "table",
}

#: The eight categories, training categories of the paper first.
CATEGORIES: tuple[str, ...] = tuple(PARTNET_CATEGORIES.values())

#: The platform's category name -> PartNet-Mobility `model_cat`.
MODEL_CATS: dict[str, str] = {v: k for k, v in PARTNET_CATEGORIES.items()}


def category_from_model_cat(model_cat: str, path: str | Path) -> str:
    """Map a `model_cat` read from the file `path` to its category; unknown names raise."""
    try:
        return PARTNET_CATEGORIES[model_cat]
    except KeyError:
        known = ", ".join(sorted(PARTNET_CATEGORIES))
        raise UnknownCategoryError(
            path, f"unknown model_cat {model_cat!r}; the known categories are {known}"
        ) from None


def extra_category(model_cat: str) -> str:
    """The platform's name of a category outside the eight: `KitchenPot` -> `kitchen_pot`."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", model_cat).lower()
