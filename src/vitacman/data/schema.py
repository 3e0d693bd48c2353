"""The view sample contract: one dict per rendered view, checked before it is stored.

Camera frame = OpenCV (x right, y down, z forward), metres, radians. Shapes use H, W (image),
N (sampled points) and K (movable parts; part k has index k-1 in every (K, ...) array); N and K
vary per sample but must agree across the fields of one sample.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

FORMAT_VERSION = 2
"""Version of the on-disk format (shard layout and JSON manifests); bumped on any change.
2: `part_semantic` added (the direction protocol needs each part's class)."""

SPLITS = ("train", "val", "test")

STRING_FIELDS = ("sample_id", "object_id", "category", "split")

ARRAY_FIELDS: dict[str, tuple[np.dtype, tuple]] = {
    "rgb": (np.dtype(np.uint8), ("H", "W", 3)),
    "depth": (np.dtype(np.float32), ("H", "W")),  # metres, 0 where no surface
    "movable_image": (np.dtype(np.int16), ("H", "W")),  # 0 fixed/background, k movable part k
    "holdable_image": (np.dtype(np.int16), ("H", "W")),  # 0 none, k a handle of part k
    "pixels": (np.dtype(np.int32), ("N", 2)),  # (row v, column u) of each point
    "points": (np.dtype(np.float32), ("N", 3)),
    "colors": (np.dtype(np.uint8), ("N", 3)),
    "normals": (np.dtype(np.float32), ("N", 3)),
    "movable": (np.dtype(np.int16), ("N",)),
    "holdable": (np.dtype(np.int16), ("N",)),
    "flows": (np.dtype(np.float32), ("K", "N", 3)),  # displacement for a small opening of joint k
    "joint_type": (np.dtype(np.int8), ("K",)),  # 0 revolute, 1 prismatic
    "joint_axis": (np.dtype(np.float32), ("K", 3)),
    "joint_origin": (np.dtype(np.float32), ("K", 3)),
    "open_sign": (np.dtype(np.int8), ("K",)),  # +1 / -1
    "joint_limits": (np.dtype(np.float32), ("K", 2)),
    "flow_delta": (np.dtype(np.float32), ("K",)),
    "qpos": (np.dtype(np.float32), ("K",)),
    "visible_points": (np.dtype(np.int32), ("K",)),
    # each part's class: its GAPartNet class (hinge_door, slider_drawer, hinge_lid, slider_lid,
    # hinge_handle) or, outside GAPartNet, its PartNet-Mobility label (tray, rack, ...); ASCII
    "part_semantic": (np.dtype("S32"), ("K",)),
    "intrinsics": (np.dtype(np.float32), (3, 3)),
    "T_world_cam": (np.dtype(np.float32), (4, 4)),
}

_PART_IDS = ("movable_image", "holdable_image", "movable", "holdable")
_ALLOWED = {"joint_type": (0, 1), "open_sign": (-1, 1)}


def resolve_fields(fields: Iterable[str] | None) -> tuple[str, ...]:
    """The array fields to read or check: all of them for None, else `fields` (validated)."""
    if fields is None:
        return tuple(ARRAY_FIELDS)
    fields = tuple(fields)
    unknown = [f for f in fields if f not in ARRAY_FIELDS]
    if unknown:
        raise ValueError(f"unknown array field(s) {unknown}; known: {list(ARRAY_FIELDS)}")
    return fields


def check_view(sample: Mapping, fields: Iterable[str] | None = None) -> dict[str, int]:
    """Check `sample` against the contract; return the sizes {H, W, N, K} that it fixes.

    All string fields are required; of the arrays, `fields` (default: all) are required and
    checked for type, dtype and shape; keys outside the contract are rejected. Part ids must lie
    in [0, K] (when K is fixed by a checked field), joint_type in {0, 1}, open_sign in {-1, +1},
    and pixels inside the image. Raises ValueError naming the offending field.
    """
    if not isinstance(sample, Mapping):
        raise ValueError(f"a view sample must be a mapping, got {type(sample).__name__}")
    unknown = sorted(set(sample) - set(STRING_FIELDS) - set(ARRAY_FIELDS))
    if unknown:
        raise ValueError(f"view sample has field(s) outside the contract: {unknown}")
    for name in STRING_FIELDS:
        value = sample.get(name)
        if not isinstance(value, str) or not value:
            raise ValueError(f"view field '{name}' must be a non-empty str, got {value!r}")
    if sample["split"] not in SPLITS:
        raise ValueError(f"view field 'split' must be one of {SPLITS}, got {sample['split']!r}")
    names = resolve_fields(fields)
    dims: dict[str, int] = {}
    for name in names:
        _check_array(name, sample.get(name), dims)
    for name in names:
        _check_values(name, sample[name], dims)
    return dims


def _check_array(name: str, arr, dims: dict[str, int]) -> None:
    dtype, shape = ARRAY_FIELDS[name]
    if arr is None:
        raise ValueError(f"view field '{name}' is missing")
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"view field '{name}' must be a numpy array, got {type(arr).__name__}")
    if arr.dtype != dtype:
        raise ValueError(f"view field '{name}' must have dtype {dtype}, got {arr.dtype}")
    if arr.ndim != len(shape):
        raise ValueError(f"view field '{name}' must have shape {shape}, got {arr.shape}")
    for size, want in zip(arr.shape, shape, strict=True):
        if isinstance(want, str):
            want = dims.setdefault(want, size)
        if size != want:
            raise ValueError(
                f"view field '{name}' has shape {arr.shape}, expected {shape} with {dims}"
            )


def _check_values(name: str, arr: np.ndarray, dims: dict[str, int]) -> None:
    if arr.size == 0:
        return
    if name in _PART_IDS:
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or ("K" in dims and hi > dims["K"]):
            raise ValueError(
                f"view field '{name}' holds part ids in [{lo}, {hi}], "
                f"outside [0, K={dims.get('K')}]"
            )
    elif name in _ALLOWED and not np.isin(arr, _ALLOWED[name]).all():
        raise ValueError(f"view field '{name}' must take values in {_ALLOWED[name]}, got {arr}")
    elif name == "pixels" and "H" in dims:
        inside = (arr >= 0).all(axis=1) & (arr[:, 0] < dims["H"]) & (arr[:, 1] < dims["W"])
        if not inside.all():
            raise ValueError(
                f"view field 'pixels' has (v, u) outside the {dims['H']}x{dims['W']} image"
            )


def semantic_array(labels: Iterable[str]) -> np.ndarray:
    """(K,) `part_semantic` field from part labels; ValueError for a non-ASCII or too long one."""
    width = ARRAY_FIELDS["part_semantic"][0].itemsize
    encoded = []
    for label in labels:
        try:
            raw = str(label).encode("ascii")
        except UnicodeEncodeError:
            raise ValueError(f"part label {label!r} is not ASCII") from None
        if len(raw) > width:
            raise ValueError(f"part label {label!r} is longer than {width} characters")
        encoded.append(raw)
    return np.array(encoded, dtype=ARRAY_FIELDS["part_semantic"][0]).reshape(len(encoded))


def semantic_labels(field: np.ndarray) -> list[str]:
    """The part labels of a `part_semantic` field, as str."""
    return [bytes(x).decode("ascii") for x in np.asarray(field).reshape(-1)]
