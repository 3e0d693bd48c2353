"""The library side of `vitacman-assets`: make or find the objects, split them, write the index.

`source: procedural` writes `per_category` objects of each category into `output_dir` as
<category>_<index:04d> folders (resumable: complete folders made with the same seed and ranges
are kept, other ones are refused); `source: partnet_mobility` indexes the PartNet-Mobility
folders under `partnet_dir` in place (the URDFs with PartNet's handles split off go to
`output_dir/derived/`); categories outside the eight are indexed as extra, test-only categories
(`extra_categories: true`) or skipped and listed.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from vitacman.assets.categories import CATEGORIES
from vitacman.assets.errors import AssetError, UnknownCategoryError
from vitacman.assets.index import IndexEntry, write_index
from vitacman.assets.loader import META, MOBILITY_URDF, load_object
from vitacman.assets.model import ObjectModel
from vitacman.assets.procedural import build_object, object_seed
from vitacman.assets.procedural.writer import write_object
from vitacman.assets.split import assign_splits

GENERATOR_VERSION = 1


@dataclass(frozen=True)
class CatalogResult:
    """Where the index went, what it holds, the folders skipped and one line per object the
    loader changed (PartNet-Mobility only)."""

    output_dir: Path
    index_json: Path
    index_csv: Path
    counts: dict[str, dict[str, int]]
    skipped: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _provenance(seed: int, index: int, ranges: Mapping) -> dict:
    digest = hashlib.sha256(json.dumps(ranges, sort_keys=True).encode()).hexdigest()[:16]
    return {
        "generator_version": GENERATOR_VERSION,
        "seed": int(seed),
        "index": int(index),
        "ranges_sha256": digest,
    }


def object_id(category: str, index: int) -> str:
    return f"{category}_{index:04d}"


def generate_procedural(
    output_dir: Path,
    categories,
    per_category: int,
    seed: int,
    generator: Mapping,
    progress: bool = True,
) -> list[ObjectModel]:
    """Write the missing objects, keep the complete ones; returns every requested object's model."""
    output_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(c, i) for c in categories for i in range(per_category)]
    models = []
    for category, index in tqdm(jobs, desc="vitacman-assets", unit="object", disable=not progress):
        folder = output_dir / object_id(category, index)
        ranges = {"category": generator[category], "common": generator["common"]}
        provenance = _provenance(seed, index, ranges)
        if folder.exists():
            found = (
                json.loads((folder / META).read_text()).get("vitacman")
                if (folder / META).is_file()
                else None
            )
            if found != provenance:
                raise AssetError(
                    folder / META,
                    f"was generated with other settings ({found}, now {provenance}); "
                    "choose another assets.output_dir or delete the folder",
                )
        else:
            spec = build_object(
                category,
                folder.name,
                object_seed(seed, category, index),
                generator[category],
                generator["common"],
            )
            write_object(spec, folder, provenance)
        models.append(load_object(folder))
    return models


def index_partnet(
    root: Path, categories, progress: bool = True, strict: bool = False,
    derived_dir: Path | None = None, extra_categories: bool = True,
) -> tuple[list[ObjectModel], list[str]]:
    """Load every object folder under `root`; those of the eight categories outside
    `categories`, those of other categories unless `extra_categories`, and (unless `strict`)
    those that cannot be read, are skipped and listed with the reason. The loader's one-line
    notes are kept in each model (`ObjectModel.notes`), not warned."""
    if not root.is_dir():
        raise AssetError(root, "PartNet-Mobility folder not found (set assets.partnet_dir)")
    folders = sorted(p for p in root.iterdir() if (p / MOBILITY_URDF).is_file())
    if not folders:
        raise AssetError(root, f"no object folders (sub-folders with {MOBILITY_URDF})")
    models, skipped = [], []
    for folder in tqdm(folders, desc="vitacman-assets", unit="object", disable=not progress):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # the notes, kept in the model
                model = load_object(folder, derived_dir, extra_categories)
        except UnknownCategoryError as err:
            skipped.append(f"{folder.name}: {err.problem}")
            continue
        except AssetError as err:  # a broken folder: one object lost, not the index
            if strict:
                raise
            skipped.append(f"{folder.name}: unreadable: {err}")
            continue
        if model.extra or model.category in categories:
            models.append(model)
        else:
            skipped.append(f"{folder.name}: category {model.category} not requested")
    return models, skipped


def build_catalog(assets: Mapping, split: Mapping, seed: int) -> CatalogResult:
    """Run `vitacman-assets` on plain config dicts (the `assets` and `split` nodes)."""
    categories = list(assets["categories"])
    unknown = [c for c in categories if c not in CATEGORIES]
    if unknown:
        raise ValueError(
            f"assets.categories: unknown {unknown}; the categories are {list(CATEGORIES)}"
        )
    output_dir = Path(assets["output_dir"])
    progress = bool(assets.get("progress", True))
    skipped: list[str] = []
    if assets["source"] == "procedural":
        models = generate_procedural(
            output_dir, categories, int(assets["per_category"]), seed, assets["generator"], progress
        )
    elif assets["source"] == "partnet_mobility":
        models, skipped = index_partnet(Path(assets["partnet_dir"]), categories, progress,
                                        bool(assets.get("strict", False)),
                                        output_dir / "derived",
                                        bool(assets.get("extra_categories", True)))
    else:
        raise ValueError(
            f"assets.source must be procedural or partnet_mobility, got {assets['source']!r}"
        )
    # extra categories (outside the paper's eight) are held out: test only
    splits = assign_splits({m.object_id: m.category for m in models if not m.extra}, split, seed)
    splits.update((m.object_id, "test") for m in models if m.extra)
    entries = [IndexEntry(m, splits[m.object_id]) for m in models]
    counts: dict[str, dict[str, int]] = {}
    for e in entries:
        counts.setdefault(e.model.category, {}).setdefault(e.split, 0)
        counts[e.model.category][e.split] += 1
    extra = sorted({m.category for m in models if m.extra})
    info = {"source": assets["source"], "seed": int(seed), "split": dict(split), "counts": counts,
            "extra_categories": extra}
    index_json, index_csv = write_index(output_dir, entries, info)
    notes = [f"{m.object_id}: " + "; ".join(m.notes) for m in models if m.notes]
    return CatalogResult(output_dir, index_json, index_csv, counts, skipped, notes)


def procedural_catalog(output_dir: str | Path, categories: Sequence[str], per_category: int = 1,
                       seed: int = 0, split: str = "paper") -> CatalogResult:
    """`vitacman-assets` with the project's default generator ranges and split, in one call:
    `per_category` procedural objects of each category into `output_dir` (tests, benchmarks)."""
    from omegaconf import OmegaConf

    from vitacman.config import compose

    cfg = compose("assets", [f"assets.output_dir={output_dir}", f"split={split}",
                             f"assets.per_category={per_category}",
                             f"assets.categories=[{','.join(categories)}]",
                             "assets.progress=false"])
    return build_catalog(OmegaConf.to_container(cfg.assets, resolve=True),
                         OmegaConf.to_container(cfg.split, resolve=True), seed)
