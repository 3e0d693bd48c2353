"""Dataset storage: the view sample contract, HDF5 shards with a JSON manifest, and the COCO
detection export. See `schema`, `shards`, `manifest` and `coco` for the formats."""

from vitacman.data.coco import CATEGORIES, CocoWriter, export_coco, image_file_name, merge_coco
from vitacman.data.manifest import merge_manifests, read_manifest, shard_summary, write_manifest
from vitacman.data.schema import (
    ARRAY_FIELDS,
    FORMAT_VERSION,
    SPLITS,
    STRING_FIELDS,
    check_view,
)
from vitacman.data.shards import ShardReader, ShardWriter, ViewDataset, read_shard

__all__ = [
    "ARRAY_FIELDS",
    "CATEGORIES",
    "FORMAT_VERSION",
    "SPLITS",
    "STRING_FIELDS",
    "CocoWriter",
    "ShardReader",
    "ShardWriter",
    "ViewDataset",
    "check_view",
    "export_coco",
    "image_file_name",
    "merge_coco",
    "merge_manifests",
    "read_manifest",
    "read_shard",
    "shard_summary",
    "write_manifest",
]
