"""The movable/holdable part detector: a DINOv3-style ViT backbone and a DETR head
(`net.build_detector`), its LightningModule, and `load_detector` for inference."""

from vitacman.models.detector.predictor import Detector, load_detector

__all__ = ["Detector", "load_detector"]
