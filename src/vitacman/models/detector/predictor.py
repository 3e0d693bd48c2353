"""Inference: a trained detector as `Detector.predict(rgb) -> Detections`.

The image (H, W, 3) uint8 is resized to the network's `image_size`; boxes come back in the
input image's pixels (xyxy, x right, y down). Post-processing (`model.net.postprocess`, each
overridable): the `top_k` best (query, class) scores of the sigmoid outputs, those at or above
`score_threshold`, class-wise NMS at `nms_iou`, at most `max_detections`. With `hflip_tta`
(test-time augmentation) the network also sees the mirrored image; its queries, mirrored back,
join the image's own before the top-k and NMS (a batch twice as large).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from vitacman.models.checkpoints import check_state, read_net_state
from vitacman.models.detector.box_ops import batched_nms, cxcywh_to_xyxy
from vitacman.models.detector.net import DetectorNet, build_detector
from vitacman.perception.detections import Detections

DEFAULT_POSTPROCESS = {"score_threshold": 0.3, "nms_iou": 0.7, "top_k": 100,
                       "max_detections": 50, "hflip_tta": False}


def postprocess(logits: torch.Tensor, boxes: torch.Tensor, image_size: tuple[int, int],
                settings: Mapping) -> Detections:
    """Detections of one image from the last layer's logits (Q, C) and boxes (Q, 4)
    (normalised cxcywh); image_size (H, W) of the image the boxes are scaled to."""
    height, width = image_size
    scores = logits.float().sigmoid().flatten()
    top = torch.topk(scores, min(int(settings["top_k"]), scores.numel())).indices
    n_classes = logits.shape[-1]
    query, labels = top // n_classes, top % n_classes + 1
    scale = torch.tensor([width, height, width, height], dtype=torch.float32)
    xyxy = cxcywh_to_xyxy(boxes[query].float()) * scale
    xyxy = torch.minimum(xyxy.clamp(min=0), scale)
    scores = scores[top]
    keep = scores >= float(settings["score_threshold"])
    xyxy, labels, scores = xyxy[keep], labels[keep], scores[keep]
    kept = batched_nms(xyxy, scores, labels, float(settings["nms_iou"]))
    kept = kept[: int(settings["max_detections"])]
    return Detections(xyxy[kept].numpy().astype(np.float32), labels[kept].numpy().astype(np.int64),
                      scores[kept].numpy().astype(np.float32), (int(height), int(width)))


def merge_mirrored(logits: torch.Tensor, boxes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Logits (2B, Q, C) and boxes (2B, Q, 4) (normalised cxcywh) of B images followed by their
    mirror images -> (B, 2Q, C), (B, 2Q, 4): each image's queries, then its mirror's, mirrored
    back (cx -> 1 - cx)."""
    half = logits.shape[0] // 2
    mirrored = boxes[half:].clone()
    mirrored[..., 0] = 1.0 - mirrored[..., 0]
    return (torch.cat([logits[:half], logits[half:]], dim=1),
            torch.cat([boxes[:half], mirrored], dim=1))


def to_network_input(rgb: np.ndarray, image_size: tuple[int, int]) -> torch.Tensor:
    """(H, W, 3) uint8 -> (3, h, w) float in [0, 1] at image_size (W, H) of the network."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    if (rgb.shape[1], rgb.shape[0]) != tuple(image_size):
        rgb = cv2.resize(rgb, tuple(image_size), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float() / 255.0


class Detector:
    """A DetectorNet in eval mode with its post-processing settings."""

    def __init__(self, net: DetectorNet, postprocess: Mapping | None = None,
                 device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.settings = {**DEFAULT_POSTPROCESS, **(postprocess or {})}

    @torch.no_grad()
    def predict_batch(self, images: Sequence[np.ndarray]) -> list[Detections]:
        batch = torch.stack([to_network_input(im, self.net.image_size) for im in images])
        if self.settings["hflip_tta"]:
            batch = torch.cat([batch, batch.flip(-1)])
        out = self.net(batch.to(self.device))
        logits, boxes = out["logits"][-1].cpu(), out["boxes"][-1].cpu()
        if self.settings["hflip_tta"]:
            logits, boxes = merge_mirrored(logits, boxes)
        return [postprocess(logits[i], boxes[i], im.shape[:2], self.settings)
                for i, im in enumerate(images)]

    def predict(self, rgb: np.ndarray) -> Detections:
        return self.predict_batch([rgb])[0]


def read_detector_checkpoint(path: str | Path) -> tuple[dict, dict]:
    """(model config, net state dict) of a Lightning checkpoint or an exported `model.pt`;
    ValueError when the file holds another kind of model."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"detector checkpoint {path} does not exist")
    config, state = read_net_state(path)
    if config is None:
        raise ValueError(f"{path}: records no model config (a detector checkpoint does)")
    if config.get("kind") != "detector":
        raise ValueError(f"{path}: a checkpoint of model {config.get('name')!r} "
                         f"(kind {config.get('kind')!r}), not a detector")
    return config, state


def load_detector(path: str | Path, device: str | torch.device = "cpu",
                  postprocess: Mapping | None = None) -> Detector:
    """The detector of a checkpoint; `postprocess` overrides the recorded settings."""
    config, state = read_detector_checkpoint(path)
    net_cfg = dict(config["net"])
    net_cfg["backbone"] = {**net_cfg["backbone"], "pretrained": None}  # weights come from `state`
    net = build_detector(net_cfg)
    check_state(net, state, path, config.get("name") or "detector")
    net.load_state_dict(state)
    return Detector(net, {**(net_cfg.get("postprocess") or {}), **(postprocess or {})}, device)
