"""The object index: index.json (with every ObjectModel) and index.csv, side by side.

Paths inside the index folder are stored relative to it, so the folder can move; `read_index`
makes them absolute again. CSV columns: object_id, category, split, num_movable_parts,
joint_types (";"-joined, in part order), folder.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from vitacman.assets.model import ObjectModel

INDEX_JSON = "index.json"
INDEX_CSV = "index.csv"
CSV_COLUMNS = ("object_id", "category", "split", "num_movable_parts", "joint_types", "folder")


@dataclass(frozen=True)
class IndexEntry:
    model: ObjectModel
    split: str

    def row(self, root: Path) -> dict:
        return {
            "object_id": self.model.object_id,
            "category": self.model.category,
            "split": self.split,
            "num_movable_parts": len(self.model.movable_parts),
            "joint_types": ";".join(self.model.joint_types),
            "folder": _relative(self.model.folder, root),
        }


def _relative(path: Path, root: Path) -> str:
    path, root = Path(path).resolve(), Path(root).resolve()
    return os.path.relpath(path, root) if path.is_relative_to(root) else str(path)


def write_index(root: Path, entries: Sequence[IndexEntry], info: Mapping) -> tuple[Path, Path]:
    """Write root/index.json (`info` + one record per entry) and root/index.csv."""
    root.mkdir(parents=True, exist_ok=True)
    records = []
    for entry in entries:
        model = entry.model.to_dict()
        model["urdf_path"] = _relative(Path(entry.model.urdf_path), root)
        if entry.model.source_folder:
            model["source_folder"] = _relative(Path(entry.model.source_folder), root)
        records.append({**entry.row(root), "model": model})
    json_path, csv_path = root / INDEX_JSON, root / INDEX_CSV
    json_path.write_text(json.dumps({**info, "objects": records}, indent=2, sort_keys=True) + "\n")
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(entry.row(root) for entry in entries)
    return json_path, csv_path


def read_index(path: str | Path) -> list[IndexEntry]:
    """The entries of an index.json, with absolute URDF paths."""
    path = Path(path)
    root = path.parent
    entries = []
    for record in json.loads(path.read_text())["objects"]:
        model = dict(record["model"])
        model["urdf_path"] = str((root / model["urdf_path"]).resolve())
        if model.get("source_folder"):
            model["source_folder"] = str((root / model["source_folder"]).resolve())
        entries.append(IndexEntry(ObjectModel.from_dict(model), record["split"]))
    return entries
