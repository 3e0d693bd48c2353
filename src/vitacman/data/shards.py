"""HDF5 shards of view samples, and a map-style torch Dataset over many of them.

Layout of one shard file (any HDF5 tool can read it, e.g. `h5ls -r shard_0000.h5`)::

    /                       attrs: format="vitacman.views", format_version, num_samples
    /index/<string field>   (S,) UTF-8 strings: sample_id, object_id, category, split
    /samples/000000 ...     one group per sample, in write order; attrs: the string fields;
                            one dataset per array field, dtype and shape as in
                            `vitacman.data.schema`, a single chunk each, compressed

Each array is one chunk because it is always read whole. A shard is written to
`<name>.tmp` and renamed onto its final name only when its writer closes without error, so a
shard under its final name is always complete.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import h5py
import numpy as np
from torch.utils.data import Dataset

from vitacman.data._atomic import commit, temp_path
from vitacman.data.manifest import read_manifest
from vitacman.data.schema import (
    ARRAY_FIELDS,
    FORMAT_VERSION,
    STRING_FIELDS,
    check_view,
    resolve_fields,
)

SHARD_FORMAT = "vitacman.views"
COMPRESSION = {
    "gzip": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
    "lzf": {"compression": "lzf", "shuffle": True},
    None: {},
}


def _group_name(i: int) -> str:
    return f"samples/{i:06d}"


class ShardWriter:
    """Context manager writing view samples to one shard; the file appears on clean exit.

    `compression` is "gzip" (level 1 with byte shuffle, the default: readable by every HDF5
    tool; level 4 measured no smaller and 1.5x slower), "lzf" (faster, larger, needs h5py's
    filter to read) or None. An existing shard at `path` raises FileExistsError unless
    `overwrite`; it is only replaced once the new shard is complete. On an exception (or a
    KeyboardInterrupt) the temporary file is removed.
    """

    def __init__(self, path: str | os.PathLike, *, compression: str | None = "gzip",
                 overwrite: bool = False):
        if compression not in COMPRESSION:
            raise ValueError(f"compression must be one of {list(COMPRESSION)}, got {compression!r}")
        self.path = Path(path)
        self.overwrite = overwrite
        self._filters = COMPRESSION[compression]
        self._tmp = temp_path(self.path)
        self._file: h5py.File | None = None
        self._index: dict[str, list[str]] = {}
        self._ids: set[str] = set()

    def __enter__(self) -> ShardWriter:
        if self.path.exists() and not self.overwrite:
            raise FileExistsError(f"shard {self.path} exists (pass overwrite=True to replace it)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = h5py.File(self._tmp, "w")
        self._index = {name: [] for name in STRING_FIELDS}
        self._ids = set()
        return self

    def __len__(self) -> int:
        return len(self._ids)

    def write(self, sample: dict) -> None:
        """Append one view sample. It is checked against the full contract first: a
        ValueError leaves the shard as it was, so the caller may skip the sample and go on."""
        if self._file is None:
            raise RuntimeError("ShardWriter.write outside its `with` block")
        check_view(sample)
        if sample["sample_id"] in self._ids:
            raise ValueError(f"view field 'sample_id': {sample['sample_id']!r} is already written")
        group = self._file.create_group(_group_name(len(self)))
        self._ids.add(sample["sample_id"])
        for name in STRING_FIELDS:
            group.attrs[name] = sample[name]
            self._index[name].append(sample[name])
        for name in ARRAY_FIELDS:
            arr = sample[name]
            filters = self._filters if arr.size else {}
            group.create_dataset(name, data=arr, chunks=arr.shape if filters else None, **filters)

    def __exit__(self, exc_type, exc, tb) -> None:
        file, self._file = self._file, None
        try:
            try:
                if exc_type is None:
                    for name, values in self._index.items():
                        file.create_dataset(f"index/{name}", data=values, dtype=h5py.string_dtype())
                    file.attrs.update(format=SHARD_FORMAT, format_version=FORMAT_VERSION,
                                      num_samples=len(self))
            finally:
                file.close()
            if exc_type is None:
                commit(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)


class ShardReader:
    """Random access to the samples of one complete shard: `reader[i]` -> view dict.

    `fields` limits the arrays read (default: all); the string fields always come along.
    """

    def __init__(self, path: str | os.PathLike, fields: Iterable[str] | None = None):
        self.path = Path(path)
        self.fields = resolve_fields(fields)
        # Shards are immutable once renamed into place: no HDF5 file locking (often
        # unsupported on cluster file systems).
        self._file = h5py.File(self.path, "r", locking=False)
        try:
            attrs = self._file.attrs
            if attrs.get("format") != SHARD_FORMAT or attrs.get("format_version") != FORMAT_VERSION:
                raise ValueError(
                    f"{self.path} is not a complete {SHARD_FORMAT} shard of format version "
                    f"{FORMAT_VERSION} (format={attrs.get('format')!r}, "
                    f"version={attrs.get('format_version')!r})"
                )
            self._index = {name: self._file[f"index/{name}"].asstr()[()].tolist()
                           for name in STRING_FIELDS}
        except BaseException:
            self._file.close()
            raise

    def __len__(self) -> int:
        return len(self._index["sample_id"])

    def keys(self) -> list[str]:
        """Sample ids in shard order."""
        return list(self._index["sample_id"])

    def entries(self) -> list[dict[str, str]]:
        """The string fields of every sample, in shard order (no array is read)."""
        columns = [self._index[name] for name in STRING_FIELDS]
        return [dict(zip(STRING_FIELDS, row, strict=True)) for row in zip(*columns, strict=True)]

    def __getitem__(self, i: int) -> dict:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"sample {i} out of range for {self.path} with {n} samples")
        i %= n
        group = self._file[_group_name(i)]
        sample: dict = {name: self._index[name][i] for name in STRING_FIELDS}
        for name in self.fields:
            sample[name] = group[name][()]
        return sample

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> ShardReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_shard(path: str | os.PathLike) -> list[str]:
    """The sample ids of a shard, in order."""
    with ShardReader(path, fields=()) as reader:
        return reader.keys()


class ViewDataset(Dataset):
    """Map-style dataset over the samples of many shards: index -> view dict (numpy arrays).

    `source` is a manifest JSON path (shard paths relative to its folder), a sequence of
    manifests (the union of their datasets, in that order; a sample id in two of them is an
    error) or a sequence of shard paths (their indexes are read once here). `fields` limits
    the arrays read; `split` keeps only that split, `categories` (a sequence) only those object
    categories.
    `entries[i]` holds the string fields of sample i without reading it.
    Shard files are opened lazily by the process that reads them and never reused across a
    fork or pickled, so DataLoader workers (fork or spawn) and DDP ranks with a
    DistributedSampler each open their own handles.
    """

    def __init__(self, source: str | os.PathLike | Sequence[str | os.PathLike],
                 fields: Iterable[str] | None = None, split: str | None = None,
                 categories: Sequence[str] | None = None):
        self.fields = resolve_fields(fields)
        if isinstance(source, (str, os.PathLike)):
            if Path(source).suffix != ".json":
                raise ValueError(f"{source}: pass a manifest .json or a list of shard paths")
            shards, sizes, entries = _from_manifest(Path(source))
        elif source and all(Path(p).suffix == ".json" for p in source):
            shards, sizes, entries = _from_manifests([Path(p) for p in source])
        else:
            shards, sizes, entries = _from_shards([Path(p) for p in source])
        # (shard, index in shard) of every sample, in global order
        locations = [(s, j) for s, size in enumerate(sizes) for j in range(size)]
        keep = [i for i, e in enumerate(entries) if (split is None or e["split"] == split)
                and (categories is None or e["category"] in categories)]
        self.shards, self.sizes = shards, sizes
        self.entries = [entries[i] for i in keep]
        self._locations = np.asarray([locations[i] for i in keep], dtype=np.int64).reshape(-1, 2)
        self._readers: dict[int, ShardReader] = {}
        self._pid: int | None = None

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, i: int) -> dict:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} out of range for a dataset of {len(self)}")
        shard, local = (int(x) for x in self._locations[i])
        reader = self._reader(shard)
        sample = reader[local]
        if sample["sample_id"] != self.entries[i]["sample_id"]:
            raise ValueError(
                f"{reader.path}[{local}] is {sample['sample_id']!r}, the index says "
                f"{self.entries[i]['sample_id']!r}: the manifest is stale"
            )
        return sample

    def _reader(self, shard: int) -> ShardReader:
        if self._pid != os.getpid():  # first use, or a forked child: drop inherited handles
            self._readers, self._pid = {}, os.getpid()
        if shard not in self._readers:
            reader = ShardReader(self.shards[shard], self.fields)
            if len(reader) != self.sizes[shard]:
                reader.close()
                raise ValueError(
                    f"{reader.path} holds {len(reader)} samples, the index says {self.sizes[shard]}"
                )
            self._readers[shard] = reader
        return self._readers[shard]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_readers": {}, "_pid": None}


def _from_shards(paths: list[Path]) -> tuple[list[Path], list[int], list[dict]]:
    """Shard paths, their sizes and the string fields of all samples, from the shards."""
    sizes, entries = [], []
    for path in paths:
        with ShardReader(path, fields=()) as reader:
            entries += reader.entries()
            sizes.append(len(reader))
    return paths, sizes, entries


def _from_manifests(paths: list[Path]) -> tuple[list[Path], list[int], list[dict]]:
    """The same for the union of several manifests' datasets."""
    shards, sizes, entries = [], [], []
    for path in paths:
        more = _from_manifest(path)
        shards, sizes, entries = shards + more[0], sizes + more[1], entries + more[2]
    repeated = sorted(i for i, n in Counter(e["sample_id"] for e in entries).items() if n > 1)
    if repeated:
        raise ValueError(f"sample ids {repeated[:3]} are in more than one of "
                         f"{[str(p) for p in paths]}")
    return shards, sizes, entries


def _from_manifest(path: Path) -> tuple[list[Path], list[int], list[dict]]:
    """The same from a manifest, whose samples are grouped by shard in shard order."""
    manifest = read_manifest(path)
    shards = [path.parent / s["path"] for s in manifest["shards"]]
    sizes = [s["num_samples"] for s in manifest["shards"]]
    order = [sample["shard"] for sample in manifest["samples"]]
    if order != [s for s, n in enumerate(sizes) for _ in range(n)]:
        raise ValueError(f"{path}: samples are not grouped by shard as num_samples {sizes} says")
    entries = [{name: sample[name] for name in STRING_FIELDS} for sample in manifest["samples"]]
    return shards, sizes, entries
