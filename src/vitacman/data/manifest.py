"""JSON manifests: one summary per shard job, merged into the dataset's manifest.

Both documents carry ``format_version`` (`schema.FORMAT_VERSION`) and ``kind``. Paths are
relative to the dataset root, the folder that holds the final manifest.

Shard summary (``kind="shard_summary"``), written by a shard job beside its shard, last, so
that it marks the job as done::

    shard      "shards/shard_0003.h5", or null when the job stored no sample
    samples    [{sample_id, object_id, category, split}]   in shard order
    skipped    [{sample_id, object_id, reason}]            views rendered but not stored
    failures   [{object_id, error}]                        objects that could not be built
    seconds    float, time the job spent
    fingerprint
               a hash of the objects, settings and seed that rendered it (null if not
               given); a build resumes on a finished shard only when it matches

Manifest (``kind="manifest"``), from `merge_manifests`::

    config, seed       as given by the builder (null when not given)
    shards             [{path, num_samples}]                   in merge order
    samples            [{sample_id, object_id, category, split, shard}]   shard = index into
                       `shards`; global dataset order (shards in order, each in shard order)
    objects            {object_id: {category, split, num_samples}}  objects with samples
    counts             {total, by_split: {train, val, test}, by_category: {c: n},
                        by_split_category: {split: {c: n}}}
    skipped            {total, by_reason: {reason: n}}
    failures           [{object_id, error}]
    seconds            {total: summed over jobs (worker-seconds), per_view: total / stored
                        samples, null without samples}
"""

from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Iterable, Mapping
from pathlib import Path

from vitacman.data._atomic import write_json_atomic
from vitacman.data.schema import FORMAT_VERSION, SPLITS, STRING_FIELDS

KINDS = ("shard_summary", "manifest")
_SKIPPED_KEYS = ("sample_id", "object_id", "reason")
_FAILURE_KEYS = ("object_id", "error")


def shard_summary(*, shard: str | None, samples: Iterable[Mapping],
                  skipped: Iterable[Mapping] = (), failures: Iterable[Mapping] = (),
                  seconds: float, fingerprint: str | None = None) -> dict:
    """A checked shard summary; `samples` may be full view dicts (only string fields are kept);
    `fingerprint`: the builder's hash of what rendered the shard."""
    summary = {
        "format_version": FORMAT_VERSION,
        "kind": "shard_summary",
        "shard": shard,
        "samples": [{k: s[k] for k in STRING_FIELDS} for s in samples],
        "skipped": [{k: s[k] for k in _SKIPPED_KEYS} for s in skipped],
        "failures": [{k: f[k] for k in _FAILURE_KEYS} for f in failures],
        "seconds": float(seconds),
        "fingerprint": fingerprint,
    }
    _check_summary(summary)
    return summary


def merge_manifests(summaries: Iterable[Mapping], *, config: Mapping | None = None,
                    seed: int | None = None) -> dict:
    """Merge shard summaries (in the given order) into one manifest; see the module docstring.

    Raises ValueError on a repeated shard or sample id, or an object whose category or split
    differs between samples.
    """
    shards, samples, failures, paths = [], [], [], set()
    objects: dict[str, dict] = {}
    ids: set[str] = set()
    reasons: Counter = Counter()
    seconds = 0.0
    for summary in summaries:
        _check_summary(summary)
        seconds += summary["seconds"]
        reasons.update(s["reason"] for s in summary["skipped"])
        failures += [dict(f) for f in summary["failures"]]
        if summary["shard"] is None:
            continue
        if summary["shard"] in paths:
            raise ValueError(f"shard {summary['shard']!r} appears in two summaries")
        paths.add(summary["shard"])
        for s in summary["samples"]:
            if s["sample_id"] in ids:
                raise ValueError(f"sample {s['sample_id']!r} is repeated in {summary['shard']!r}")
            ids.add(s["sample_id"])
            obj = objects.setdefault(s["object_id"], {"category": s["category"],
                                                      "split": s["split"], "num_samples": 0})
            if (obj["category"], obj["split"]) != (s["category"], s["split"]):
                raise ValueError(
                    f"object {s['object_id']!r} is {obj['category']}/{obj['split']} and "
                    f"{s['category']}/{s['split']} in different samples"
                )
            obj["num_samples"] += 1
            samples.append({**{k: s[k] for k in STRING_FIELDS}, "shard": len(shards)})
        shards.append({"path": summary["shard"], "num_samples": len(summary["samples"])})
    by_split_category = {split: dict(sorted(Counter(
        s["category"] for s in samples if s["split"] == split).items())) for split in SPLITS}
    return {
        "format_version": FORMAT_VERSION,
        "kind": "manifest",
        "config": None if config is None else dict(config),
        "seed": seed,
        "shards": shards,
        "samples": samples,
        "objects": dict(sorted(objects.items())),
        "counts": {
            "total": len(samples),
            "by_split": {split: sum(c.values()) for split, c in by_split_category.items()},
            "by_category": dict(sorted(Counter(s["category"] for s in samples).items())),
            "by_split_category": by_split_category,
        },
        "skipped": {"total": sum(reasons.values()), "by_reason": dict(sorted(reasons.items()))},
        "failures": failures,
        "seconds": {"total": seconds, "per_view": seconds / len(samples) if samples else None},
    }


def write_manifest(path: str | os.PathLike, manifest: Mapping) -> Path:
    """Write a manifest or shard summary as JSON, atomically."""
    _check_header(manifest, path)
    if manifest["kind"] == "shard_summary":
        _check_summary(manifest)
    return write_json_atomic(path, manifest)


def read_manifest(path: str | os.PathLike) -> dict:
    """Read a manifest or shard summary; ValueError if its kind or format version is unknown."""
    with open(path, encoding="utf-8") as f:
        manifest = json.load(f)
    _check_header(manifest, path)
    return manifest


def _check_header(doc, where) -> None:
    if not isinstance(doc, Mapping) or doc.get("kind") not in KINDS:
        raise ValueError(f"{where}: not a vitacman manifest (kind must be one of {KINDS})")
    if doc.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{where}: format_version {doc.get('format_version')!r}, "
            f"this code reads {FORMAT_VERSION}"
        )


def _check_summary(summary: Mapping) -> None:
    where = f"shard summary {summary.get('shard')!r}"
    _check_header(summary, where)
    if summary["kind"] != "shard_summary":
        raise ValueError(f"{where}: kind is {summary['kind']!r}, expected 'shard_summary'")
    shard = summary.get("shard")
    if shard is not None and (not isinstance(shard, str) or not shard):
        raise ValueError(f"{where}: 'shard' must be a relative path or null")
    for key, fields in (("samples", STRING_FIELDS), ("skipped", _SKIPPED_KEYS),
                        ("failures", _FAILURE_KEYS)):
        entries = summary.get(key)
        if not isinstance(entries, list):
            raise ValueError(f"{where}: '{key}' must be a list")
        for entry in entries:
            if not isinstance(entry, Mapping):
                raise ValueError(f"{where}: '{key}' entry {entry!r} must be a mapping")
            bad = [f for f in fields if not isinstance(entry.get(f), str) or not entry[f]]
            if bad:
                raise ValueError(f"{where}: '{key}' entry {entry!r} needs non-empty str {bad}")
    if summary["samples"] and shard is None:
        raise ValueError(f"{where}: has samples but no shard")
    bad_splits = {s["split"] for s in summary["samples"]} - set(SPLITS)
    if bad_splits:
        raise ValueError(f"{where}: unknown split(s) {sorted(bad_splits)}; expected {SPLITS}")
    seconds = summary.get("seconds")
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or seconds < 0:
        raise ValueError(f"{where}: 'seconds' must be a non-negative number, got {seconds!r}")
