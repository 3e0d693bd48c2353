"""The dataset builder: objects -> rendered views -> HDF5 shards, COCO sets and a manifest.

Layout under the dataset root:

    shards/shard_0003.h5      the samples of shard 3 (complete whenever the name exists)
    shards/shard_0003.json    its summary, written last: the shard job is done
    coco/<split>/images/      RGB images of every view; coco/<split>/annotations.json (merged)
    coco/fragments/<split>/shard_0003.json   per-shard COCO fragments
    manifest.json             the merge of every summary (counts, skips, failures, seconds)

Objects are dealt to shards round-robin in index order, so a shard is an independent job
(`vitacman-build -m shard=0,1,2,3`). Each object's views come from its own generator, seeded
by the build seed and the object's id, so a sample does not depend on which shard or machine
renders it, nor on which other objects or splits the build selects. A stopped build resumes:
finished shards are kept, an unfinished one is rebuilt from scratch.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vitacman.assets.index import IndexEntry, read_index
from vitacman.data.coco import CocoWriter, merge_coco
from vitacman.data.manifest import merge_manifests, read_manifest, shard_summary, write_manifest
from vitacman.data.schema import SPLITS
from vitacman.data.shards import ShardWriter


@dataclass(frozen=True)
class BuildSettings:
    """What to render: views per object, joint and camera sampling, image settings, filters."""

    views_per_object: int = 4
    n_shards: int = 1
    max_objects_per_split_category: int | None = None
    splits: tuple[str, ...] = SPLITS
    joint_mode: str = "uniform"
    partial_max: float = 0.5
    azimuth_deg: tuple[float, float] = (-60.0, 60.0)
    elevation_deg: tuple[float, float] = (5.0, 45.0)
    distance: tuple[float, float] = (1.1, 1.8)
    lookat_jitter: float = 0.05
    ambient: tuple[float, float] = (0.2, 0.5)
    light_intensity: tuple[float, float] = (0.5, 1.2)
    randomize_materials: bool = True
    max_points: int = 16384
    min_visible_points: int = 200
    flow_delta_revolute: float = 0.02
    flow_delta_prismatic: float = 0.02
    render: dict = field(default_factory=dict)
    # split -> camera keys (the four above, or views_per_object) that replace the build's for
    # that split's objects, e.g. {"train": {"azimuth_deg": (-80, 80)}}: training views from
    # wider angles, val and test as is
    split_cameras: dict = field(default_factory=dict)
    # the part classes (semantics) of the COCO export's movable instances and their handles
    # (e.g. the direction protocol's fronts: knobs, buttons, trays left out); None: every
    # movable part
    coco_movable: tuple[str, ...] | None = None


CAMERA_KEYS = ("azimuth_deg", "elevation_deg", "distance", "lookat_jitter")


def camera_settings(settings: BuildSettings, split: str) -> dict:
    """The camera sampling of one split's objects: the build's, with that split's
    `split_cameras` entry on top (ranges as tuples)."""
    values = {key: getattr(settings, key) for key in CAMERA_KEYS}
    values.update((k, v) for k, v in settings.split_cameras.get(split, {}).items()
                  if k in CAMERA_KEYS)
    return {k: tuple(v) if isinstance(v, list | tuple) else v for k, v in values.items()}


def views_per_object(settings: BuildSettings, split: str) -> int:
    """How many views each of one split's objects gets: the build's, or its `split_cameras`
    entry's."""
    return int(settings.split_cameras.get(split, {}).get("views_per_object",
                                                          settings.views_per_object))


def check_split_cameras(split_cameras: dict) -> None:
    """Refuse a `split_cameras` entry for an unknown split or with keys other than the
    camera's, and ranges that are not (low, high) with low <= high."""
    for split, keys in split_cameras.items():
        if split not in SPLITS:
            raise ValueError(f"dataset.split_cameras: unknown split {split!r} (one of {SPLITS})")
        unknown = set(keys) - {*CAMERA_KEYS, "views_per_object"}
        if unknown:
            raise ValueError(f"dataset.split_cameras.{split}: unknown keys {sorted(unknown)} "
                             f"(camera keys: {[*CAMERA_KEYS, 'views_per_object']})")
        views = keys.get("views_per_object", 1)
        if isinstance(views, bool) or not isinstance(views, int) or views < 1:
            raise ValueError(f"dataset.split_cameras.{split}.views_per_object: expected a "
                             f"positive integer, got {views!r}")
        for key in set(keys) - {"lookat_jitter", "views_per_object"}:
            low_high = keys[key]
            if (not isinstance(low_high, list | tuple) or len(low_high) != 2
                    or low_high[0] > low_high[1]):
                raise ValueError(f"dataset.split_cameras.{split}.{key}: expected [low, high] "
                                 f"with low <= high, got {low_high!r}")


def select_objects(entries: Sequence[IndexEntry], settings: BuildSettings) -> list[IndexEntry]:
    """The index entries to render: the requested splits, at most N objects of each category
    in each split (None: all)."""
    chosen, counts = [], {}
    limit = settings.max_objects_per_split_category
    for entry in entries:
        if entry.split not in settings.splits:
            continue
        group = (entry.split, entry.model.category)
        if limit is not None and counts.get(group, 0) >= limit:
            continue
        counts[group] = counts.get(group, 0) + 1
        chosen.append(entry)
    return chosen


def shard_paths(root: Path, shard: int) -> tuple[Path, Path]:
    return root / "shards" / f"shard_{shard:04d}.h5", root / "shards" / f"shard_{shard:04d}.json"


def object_rng(seed: int, object_id: str) -> np.random.Generator:
    """The generator of one object's views: the build seed and a stable hash of its id."""
    return np.random.default_rng([seed, zlib.crc32(object_id.encode())])


def shard_fingerprint(entries: Sequence[IndexEntry], settings: BuildSettings,
                      seed: int) -> str:
    """A hash of what decides a shard's samples: its objects, the settings, the seed and the
    view seeding (by object id). A finished shard is reused only when it matches."""
    described = asdict(settings)
    for key in ("split_cameras", "coco_movable"):  # keys that came later: older shards
        if not described[key]:                     # stay reusable
            del described[key]
    record = {"objects": [e.model.object_id for e in entries], "seed": seed,
              "view_seeding": "object_id", "settings": described}
    return hashlib.sha256(json.dumps(record, sort_keys=True, default=str).encode()).hexdigest()


def _render_object(entry: IndexEntry, settings: BuildSettings, seed: int,
                   bar: tqdm) -> tuple[list[dict], list[dict]]:
    """All views of one object: (samples, skipped views). Raises on a broken object."""
    from vitacman import sim

    model = entry.model
    rng = object_rng(seed, model.object_id)
    scene = sim.ArticulatedScene(model, sim.RenderSettings(**settings.render))
    scene.set_lighting(rng, settings.ambient, settings.light_intensity)
    if settings.randomize_materials:
        scene.randomize_materials(rng)
    joints = sim.JointSampling(settings.joint_mode, settings.partial_max)
    cameras = sim.sample_cameras(scene.bounds(), views_per_object(settings, entry.split), rng,
                                 sim.CameraSampling(**camera_settings(settings, entry.split)))
    view_settings = sim.ViewSettings(settings.max_points, settings.min_visible_points,
                                     settings.flow_delta_revolute, settings.flow_delta_prismatic)
    samples, skipped = [], []
    for v, T_world_cam in enumerate(cameras):
        sample_id = f"{model.object_id}/v{v:03d}"
        qpos = sim.sample_joint_state(model, rng, joints)
        sample, reason = sim.render_view(scene, qpos, T_world_cam, rng, view_settings)
        bar.update(1)
        if sample is None:
            skipped.append({"sample_id": sample_id, "object_id": model.object_id,
                            "reason": reason})
            continue
        sample.update(sample_id=sample_id, object_id=model.object_id,
                      category=model.category, split=entry.split)
        samples.append(sample)
    return samples, skipped


def build_shard(entries: Sequence[IndexEntry], shard: int, root: Path,
                settings: BuildSettings, seed: int, progress: bool = True) -> dict:
    """Render the objects of one shard (entries: every selected object, in index order).

    Returns the shard summary; a shard already finished is read back, not rebuilt.
    """
    h5_path, summary_path = shard_paths(root, shard)
    mine = entries[shard::settings.n_shards]
    fingerprint = shard_fingerprint(mine, settings, seed)
    if summary_path.exists():
        summary = read_manifest(summary_path)
        if summary.get("fingerprint") != fingerprint:
            raise ValueError(
                f"{summary_path} was rendered with other settings, seed or objects (or by an "
                "older vitacman-build): give a new dataset.root, or delete this one to rebuild")
        if summary["shard"] is None or (root / summary["shard"]).exists():
            return summary
    from vitacman import sim

    sim.check_rendering()
    sim.configure_renderer(sim.RenderSettings(**settings.render))
    start = time.perf_counter()
    samples, skipped, failures = [], [], []
    with contextlib.ExitStack() as stack:
        writer, coco = None, {}
        total = sum(views_per_object(settings, entry.split) for entry in mine)
        bar = stack.enter_context(tqdm(total=total, desc=f"shard {shard}", unit="view",
                                       disable=not progress))
        for entry in mine:
            try:
                views, skips = _render_object(entry, settings, seed, bar)
            except Exception as err:  # a broken object must not stop the build
                failures.append({"object_id": entry.model.object_id,
                                 "error": f"{type(err).__name__}: {err}"})
                continue
            skipped += skips
            if views and writer is None:
                # overwrite: a shard renamed into place by a job killed before its summary
                writer = stack.enter_context(ShardWriter(h5_path, overwrite=True))
            for sample in views:
                writer.write(sample)
                split = sample["split"]
                if split not in coco:
                    fragment = root / "coco" / "fragments" / split / f"shard_{shard:04d}.json"
                    coco[split] = stack.enter_context(
                        CocoWriter(root / "coco", split, annotation_file=fragment,
                                   movable_semantics=settings.coco_movable))
                coco[split].add(sample)
            samples += views
    summary = shard_summary(
        shard=str(h5_path.relative_to(root)) if samples else None, samples=samples,
        skipped=skipped, failures=failures, seconds=time.perf_counter() - start,
        fingerprint=fingerprint,
    )
    write_manifest(summary_path, summary)
    return summary


def merge(root: Path, n_shards: int, config: dict | None = None, seed: int | None = None) -> dict:
    """Merge every shard summary into manifest.json and the COCO fragments per split."""
    summaries, missing = [], []
    for shard in range(n_shards):
        path = shard_paths(root, shard)[1]
        if path.exists():
            summaries.append(read_manifest(path))
        else:
            missing.append(shard)
    if missing:
        raise FileNotFoundError(f"shards {missing} of {n_shards} are not built yet under {root}")
    manifest = merge_manifests(summaries, config=config, seed=seed)
    for split in SPLITS:
        fragments = sorted((root / "coco" / "fragments" / split).glob("shard_*.json"))
        if fragments:
            merge_coco(fragments, root / "coco" / split / "annotations.json")
    write_manifest(root / "manifest.json", manifest)
    return manifest


def load_entries(index_path: Path) -> list[IndexEntry]:
    """The asset index, or a clear error saying how to make one."""
    if not index_path.exists():
        raise FileNotFoundError(
            f"no asset index at {index_path}: generate objects first, e.g. `vitacman-assets` "
            "(procedural) or `vitacman-assets assets.source=partnet_mobility "
            "assets.partnet_dir=/path/to/partnet_mobility`"
        )
    return read_index(index_path)


def format_report(manifest: dict) -> str:
    """The end-of-build summary: samples per split and category, skips, failures, timing."""
    counts = manifest["counts"]
    lines = [f"samples: {counts['total']}  " + "  ".join(
        f"{split}={n}" for split, n in counts["by_split"].items())]
    for split, cats in counts["by_split_category"].items():
        if cats:
            lines.append(f"  {split}: " + ", ".join(f"{c} {n}" for c, n in cats.items()))
    skipped = manifest["skipped"]
    lines.append(f"skipped views: {skipped['total']}" + "".join(
        f"\n  {reason}: {n}" for reason, n in skipped["by_reason"].items()))
    for failure in manifest["failures"]:
        lines.append(f"failed object {failure['object_id']}: {failure['error']}")
    per_view = manifest["seconds"]["per_view"]
    lines.append(f"seconds: {manifest['seconds']['total']:.1f} worker-seconds"
                 + (f", {per_view:.2f} s per stored view" if per_view else ""))
    return "\n".join(lines)


def settings_from_config(dataset: dict, render: dict) -> BuildSettings:
    """BuildSettings from the `dataset` and `render` config nodes (field of view in degrees)."""
    render = dict(render)
    render["fovy"] = float(np.deg2rad(render.pop("fovy_deg")))
    known = set(BuildSettings.__dataclass_fields__) - {"render"}
    unknown = set(dataset) - known - {"name", "assets_index", "root", "allow_failed_objects"}
    if unknown:
        raise ValueError(f"dataset config: unknown keys {sorted(unknown)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in dataset.items() if k in known}
    values["split_cameras"] = values.get("split_cameras") or {}  # null in the config: none
    check_split_cameras(values["split_cameras"])
    return BuildSettings(**values, render=render)


def build_config(index: str | Path, root: str | Path, *overrides: str) -> tuple[dict, dict]:
    """The (dataset, render) config dicts of `vitacman-build` for an asset index and a dataset
    root, with `vitacman-build`-style overrides (`dataset.views_per_object=3`, ...): what
    `run_build` takes, for scripts, benchmarks and tests."""
    from omegaconf import OmegaConf

    from vitacman.config import compose

    cfg = compose("build", [f"dataset.root={root}", f"dataset.assets_index={index}", *overrides])
    return (OmegaConf.to_container(cfg.dataset, resolve=True),
            OmegaConf.to_container(cfg.render, resolve=True))


def run_build(dataset: dict, render: dict, seed: int, shard: int | None,
              progress: bool = True, config: dict | None = None) -> dict | None:
    """`vitacman-build`: one shard (shard=i) or all of them, then the merge when complete.

    Returns the manifest, or None when other shards are still missing (a multirun job). When
    objects failed, the manifest (which lists them) is written and a ValueError names them,
    unless `dataset.allow_failed_objects`.
    """
    settings = settings_from_config(dataset, render)
    root = Path(dataset["root"])
    entries = select_objects(load_entries(Path(dataset["assets_index"])), settings)
    if not entries:
        raise ValueError(f"no objects of splits {settings.splits} in {dataset['assets_index']}")
    if shard is not None and not 0 <= shard < settings.n_shards:
        raise ValueError(f"shard={shard} but dataset.n_shards={settings.n_shards}")
    for s in range(settings.n_shards) if shard is None else [shard]:
        build_shard(entries, s, root, settings, seed, progress)
    if not all(shard_paths(root, s)[1].exists() for s in range(settings.n_shards)):
        return None
    manifest = merge(root, settings.n_shards, config=config, seed=seed)
    failures = manifest["failures"]
    if failures and not dataset.get("allow_failed_objects", False):
        listed = "; ".join(f"{f['object_id']}: {f['error']}" for f in failures[:5])
        more = f" (and {len(failures) - 5} more)" if len(failures) > 5 else ""
        raise ValueError(f"{len(failures)} object(s) failed to render: {listed}{more}; "
                         f"{root / 'manifest.json'} lists them; fix them, or keep the build "
                         "without them with dataset.allow_failed_objects=true")
    return manifest
