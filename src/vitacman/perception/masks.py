"""The mask stage: a detection box -> the part's pixel mask, behind one interface.

`masker(rgb, depth, detections) -> detections.with_masks(masks)`, with rgb (H, W, 3) uint8 and
depth (H, W) float32 metres (0 = invalid) of the undistorted colour frame, boxes in its pixels.

- `Sam2Masker`: SAM2 (the released checkpoint through `vitacman.perception.sam2_model`)
  prompted with each box, holes filled; needs a local checkpoint.
- `RegionMasker`: no learned weights. Inside the box, neighbouring pixels are linked where
  their depths agree (relative jump below `depth_tolerance`) and their colours agree (CIELAB
  distance below `color_tolerance`); the linked region that covers most of the box's centre is
  the part, cut to the pixels near the plane fitted to its centre (a handle linked to its
  door through its posts). Pixels without depth next to it join by colour, and holes are
  filled (a door's mask takes in its handle, as the dataset's movable masks do).
- `GroundTruthMasker`: the rendered part-id images of a synthetic capture; each box takes the
  ground-truth instance of its label whose box it overlaps best.
`ground_truth_detections` turns part-id images into detections with masks (a ground-truth
detector for simulation); `make_masker` picks a stage from the `mask` config group.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vitacman.perception.detections import Detections


def fill_holes(mask: np.ndarray, max_hole_area: int | None = None) -> np.ndarray:
    """Fill the holes of a (H, W) bool mask (those up to `max_hole_area` pixels, or all)."""
    mask = np.asarray(mask, bool)
    filled = ndimage.binary_fill_holes(mask)
    if max_hole_area is None:
        return filled
    holes, n = ndimage.label(filled & ~mask)
    if n == 0:
        return mask
    small = np.bincount(holes.ravel())[1:] <= max_hole_area
    return mask | small[np.maximum(holes - 1, 0)] & (holes > 0)


def box_pixels(box_xyxy, image_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer pixel bounds (x0, y0, x1, y1), end-exclusive, of the pixels whose centres lie in a
    continuous box (pixel u covers [u, u + 1)), clipped to the image."""
    h, w = image_size
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    return (int(np.clip(np.floor(x0), 0, w)), int(np.clip(np.floor(y0), 0, h)),
            int(np.clip(np.ceil(x1), 0, w)), int(np.clip(np.ceil(y1), 0, h)))


def box_of_mask(mask: np.ndarray) -> np.ndarray:
    """(4,) float32 xyxy box of a (H, W) bool mask (pixel u covers [u, u + 1)); zeros if empty."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return np.zeros(4, np.float32)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float32)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) IoU of xyxy boxes a (A, 4) and b (B, 4)."""
    a, b = np.asarray(a, np.float64)[:, None], np.asarray(b, np.float64)[None]
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = iw * ih
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])  # noqa: E731
    union = area(a) + area(b) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _check(rgb: np.ndarray, depth: np.ndarray, detections: Detections) -> None:
    if rgb.shape[:2] != tuple(detections.image_size) or depth.shape != rgb.shape[:2]:
        raise ValueError(f"mask stage: rgb {rgb.shape[:2]}, depth {depth.shape} and detections "
                         f"on {tuple(detections.image_size)} disagree")


# ------------------------------------------------------------------------------------- region
@dataclass(frozen=True)
class RegionMasker:
    """Depth- and colour-consistent region inside each box (no learned weights).

    depth_tolerance: neighbours link when |z1 - z2| <= tolerance * min(z1, z2);
    color_tolerance: ... and their CIELAB colours (L in 0..100) are this close;
    seed_fraction: the central part of the box (this fraction of its width and height) whose
    largest share of linked region picks the part; plane_tolerance: metres; the region is
    cut to the pixels this close to the plane fitted to its central pixels (None: no cut);
    fill_holes: fill the mask's holes (all of them when max_hole_area is None).
    """

    name = "region"
    depth_tolerance: float = 0.01
    color_tolerance: float = 12.0
    seed_fraction: float = 0.3
    plane_tolerance: float | None = 0.015
    fill_holes: bool = True
    max_hole_area: int | None = None

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, detections: Detections) -> Detections:
        _check(rgb, depth, detections)
        lab = cv2.cvtColor(np.asarray(rgb, np.float32) / 255.0, cv2.COLOR_RGB2LAB)
        depth = np.asarray(depth, np.float32)
        masks = np.zeros((len(detections), *detections.image_size), bool)
        for i, box in enumerate(detections.boxes_xyxy):  # one region per box
            masks[i] = self.segment_box(lab, depth, box)
        return detections.with_masks(masks)

    def segment_box(self, lab: np.ndarray, depth: np.ndarray, box) -> np.ndarray:
        """(H, W) bool mask of the part in one box; lab (H, W, 3) float32 CIELAB."""
        h, w = depth.shape
        x0, y0, x1, y1 = box_pixels(box, (h, w))
        out = np.zeros((h, w), bool)
        if x1 <= x0 or y1 <= y0:
            return out
        z, c = depth[y0:y1, x0:x1], lab[y0:y1, x0:x1]
        bh, bw = z.shape
        valid = np.isfinite(z) & (z > 0)
        index = np.arange(bh * bw).reshape(bh, bw)
        rows, cols = [], []
        for axis in (0, 1):  # links to the lower and the right neighbour
            a = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
            b = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
            with np.errstate(invalid="ignore"):
                near = np.abs(z[a] - z[b]) <= self.depth_tolerance * np.minimum(z[a], z[b])
            alike = np.linalg.norm(c[a] - c[b], axis=-1) <= self.color_tolerance
            link = valid[a] & valid[b] & near & alike
            rows.append(index[a][link])
            cols.append(index[b][link])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        graph = coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(bh * bw,) * 2)
        _, label = connected_components(graph, directed=False)
        label = np.where(valid.ravel(), label, -1).reshape(bh, bw)
        # the region covering most of the box's centre
        mh, mw = max(1, round(bh * self.seed_fraction)), max(1, round(bw * self.seed_fraction))
        cy, cx = (bh - mh) // 2, (bw - mw) // 2
        seed = label[cy:cy + mh, cx:cx + mw]
        seed = seed[seed >= 0]
        if seed.size == 0:
            return out
        region = label == np.bincount(seed).argmax()
        if self.plane_tolerance is not None:
            region = self._near_seed_plane(region, z, (cy, cx, mh, mw))
        # pixels without depth (edges, holes) beside the region join when their colour agrees
        mean_colour = c[region].mean(0)
        alike = np.linalg.norm(c - mean_colour, axis=-1) <= self.color_tolerance
        region |= ndimage.binary_dilation(region) & ~valid & alike
        if self.fill_holes:
            region = fill_holes(region, self.max_hole_area)
        out[y0:y1, x0:x1] = region
        return out

    def _near_seed_plane(self, region: np.ndarray, z: np.ndarray, window) -> np.ndarray:
        """The part of `region` within `plane_tolerance` (m) of the plane through its pixels in
        the central window, connected to them. A plane has 1/z affine in (u, v) under a
        pinhole camera, so the fit needs no intrinsics. This cuts a handle from the door it
        is linked to through its posts (and a door from its frame's edge faces)."""
        cy, cx, mh, mw = window
        v, u = np.nonzero(region)
        central = (v >= cy) & (v < cy + mh) & (u >= cx) & (u < cx + mw)
        if central.sum() < 3:
            return region
        A = np.c_[u, v, np.ones_like(u)].astype(np.float64)
        coef, *_ = np.linalg.lstsq(A[central], 1.0 / z[v[central], u[central]], rcond=None)
        inv = A @ coef
        with np.errstate(divide="ignore"):
            near = (inv > 0) & (np.abs(z[v, u] - 1.0 / inv) <= self.plane_tolerance)
        kept = np.zeros_like(region)
        kept[v[near], u[near]] = True
        parts, _ = ndimage.label(kept)
        seeds = parts[v[central & near], u[central & near]]
        seeds = seeds[seeds > 0]
        return parts == np.bincount(seeds).argmax() if seeds.size else kept


# --------------------------------------------------------------------------------------- SAM2
class Sam2Masker:
    """SAM2 with box prompts, holes up to `max_hole_area` filled (all when None). checkpoint: the
    released file (sam2.1_hiera_*.pt); size: its trunk (`sam2_model.HieraLayout.of`: a name,
    or the fields). The file is loaded, and its layout checked, when the masker is made."""

    name = "sam2"

    def __init__(self, checkpoint: str | Path, size="large", device: str = "cpu",
                 max_hole_area: int | None = None) -> None:
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"SAM2 checkpoint {path} does not exist")
        import transformers  # noqa: F401  (ImportError: make_masker's fallback)

        from vitacman.perception.sam2_model import HieraLayout, Sam2BoxPredictor, load_released

        self.predictor = Sam2BoxPredictor(load_released(path, HieraLayout.of(size)), device)
        self.max_hole_area = max_hole_area

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, detections: Detections) -> Detections:
        _check(rgb, depth, detections)
        masks = np.zeros((len(detections), *detections.image_size), bool)
        if len(detections):
            pred = self.predictor(np.asarray(rgb, np.uint8), detections.boxes_xyxy)
            masks = np.stack([fill_holes(m, self.max_hole_area) for m in pred])
        return detections.with_masks(masks)


# ------------------------------------------------------------------------------- ground truth
def ground_truth_instances(movable_ids: np.ndarray, holdable_ids: np.ndarray,
                           min_pixels: int = 1) -> tuple[Detections, np.ndarray]:
    """Detections with masks from part-id images (H, W): a movable instance per part k (its
    mask includes its handle) and a holdable instance per part with a handle, as in the COCO
    export; instances under `min_pixels` are left out. Scores are 1. Also returns the part id
    k of each detection."""
    from vitacman.data.coco import instance_masks

    found = [(label, k, mask) for label, k, mask in instance_masks(np.asarray(movable_ids),
                                                                    np.asarray(holdable_ids))
             if mask.sum() >= min_pixels]
    size = tuple(np.asarray(movable_ids).shape)
    if not found:
        return (Detections.empty(size).with_masks(np.zeros((0, *size), bool)),
                np.zeros(0, np.int64))
    labels = np.array([label for label, _, _ in found], np.int64)
    masks = np.stack([mask for _, _, mask in found])
    boxes = np.stack([box_of_mask(m) for m in masks])
    detections = Detections(boxes, labels, np.ones(len(labels), np.float32), size, masks)
    return detections, np.array([k for _, k, _ in found], np.int64)


def ground_truth_detections(movable_ids: np.ndarray, holdable_ids: np.ndarray,
                            min_pixels: int = 1) -> Detections:
    """The detections of `ground_truth_instances`, without their part ids."""
    return ground_truth_instances(movable_ids, holdable_ids, min_pixels)[0]


class GroundTruthDetector:
    """A detector that reads the rendered part-id images: `predict(rgb) -> Detections`."""

    name = "ground_truth"

    def __init__(self, movable_ids: np.ndarray, holdable_ids: np.ndarray,
                 min_pixels: int = 1) -> None:
        self.detections = ground_truth_detections(movable_ids, holdable_ids, min_pixels)

    def predict(self, rgb: np.ndarray) -> Detections:
        if rgb.shape[:2] != tuple(self.detections.image_size):
            raise ValueError(f"ground-truth detector: image {rgb.shape[:2]} but the part-id "
                             f"images are {tuple(self.detections.image_size)}")
        return self.detections


class GroundTruthMasker:
    """Each box takes the mask of the ground-truth instance of its label with the highest box
    IoU (empty below `min_iou`)."""

    name = "ground_truth"

    def __init__(self, movable_ids: np.ndarray, holdable_ids: np.ndarray,
                 min_iou: float = 0.1) -> None:
        self.truth = ground_truth_detections(movable_ids, holdable_ids)
        self.min_iou = min_iou

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, detections: Detections) -> Detections:
        _check(rgb, depth, detections)
        truth = self.truth
        if tuple(truth.image_size) != tuple(detections.image_size):
            raise ValueError(f"ground-truth masks are {tuple(truth.image_size)}, the detections "
                             f"{tuple(detections.image_size)}")
        iou = box_iou(detections.boxes_xyxy, truth.boxes_xyxy)
        iou = np.where(detections.labels[:, None] == truth.labels[None], iou, 0.0)
        masks = np.zeros((len(detections), *detections.image_size), bool)
        if truth.labels.size:
            best = iou.argmax(1)
            hit = iou[np.arange(len(detections)), best] >= self.min_iou
            masks[hit] = truth.masks[best[hit]]
        return detections.with_masks(masks)


# ------------------------------------------------------------------------------------- config
def make_masker(cfg: Mapping, ground_truth=None):
    """The mask stage of the `mask` config group: name auto | sam2 | region | ground_truth.

    auto: SAM2 when `sam2.checkpoint` is set and `transformers` imports, else the region stage
    (with a warning when a checkpoint was given but SAM2 cannot run). ground_truth needs a
    `vitacman.capture.ground_truth.CaptureGroundTruth`. Returns (masker, description).
    """
    name = cfg.get("name", "auto")
    sam = cfg.get("sam2") or {}
    region = cfg.get("region") or {}
    if name == "ground_truth":
        if ground_truth is None:
            raise ValueError("mask=ground_truth needs the capture's ground truth "
                             "(capture.ground_truth=.../ground_truth.json)")
        return GroundTruthMasker(ground_truth.movable_ids, ground_truth.holdable_ids), \
            "ground truth (rendered part ids)"
    if name in ("auto", "sam2") and sam.get("checkpoint"):
        try:
            masker = Sam2Masker(sam["checkpoint"], sam.get("size", "large"),
                                sam.get("device", "cpu"), sam.get("max_hole_area"))
            return masker, f"sam2 ({sam['checkpoint']})"
        except ImportError as err:
            if name == "sam2":
                raise ValueError(f"mask=sam2: transformers does not import ({err}); make "
                                 "setup installs it, or use mask=region") from None
            why = f"sam2 cannot run: transformers does not import ({err})"
            warnings.warn(f"mask stage: {why}; using the depth/colour region instead",
                          stacklevel=2)
    elif name == "sam2":
        raise ValueError("mask=sam2 needs mask.sam2.checkpoint=/path/to/sam2.1_hiera_*.pt")
    elif name == "auto":
        why = "no SAM2 checkpoint (mask.sam2.checkpoint)"
    elif name != "region":
        raise ValueError(f"unknown mask stage {name!r}; known: auto, sam2, region, ground_truth")
    masker = RegionMasker(**region)
    return masker, "region (depth/colour, no learned weights)" + (
        f": {why}" if name == "auto" else "")
