"""Benchmark: the part detector on this machine, CPU scale (experiment=detector_smoke: 256x192,
6-block 192-wide ViT/16 beside a conv spatial prior, dense proposals, 3 decoder layers, 50
queries), the same at 512x384 with the ViT on a 256x192 copy (experiment=detector_hires) and
the paper's model (model=detector: ViT-S/16 at 512x384, 6 decoder layers), and the two-stage
detector (smoke's model on the image, experiment=detector_handles' on 192x192 crops of the
`--parts` best movable parts).

Prints inference milliseconds per image (batch 1, median of repeats, the models in turn, including
post-processing), training images per second (forward + set loss with Hungarian matching +
backward + AdamW on batches of `--batch` images with 4 boxes each), parameter counts, and the
ratios hires/smoke, paper/smoke, cascade/smoke and smoke with `hflip_tta` (the mirrored image
too) / smoke, measured in the same run.

    python benchmarks/bench_detector.py [--batch 2] [--repeats 5] [--threads N] [--parts 4]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import torch
from omegaconf import OmegaConf

from _common import timed_together
from vitacman.config import compose
from vitacman.models.detector.cascade import CascadeDetector
from vitacman.models.detector.losses import SetCriterion
from vitacman.models.detector.net import build_detector
from vitacman.models.detector.predictor import Detector
from vitacman.perception.detections import MOVABLE

SIZES = {"smoke": ["experiment=detector_smoke"], "hires": ["experiment=detector_hires"],
         "paper": ["model=detector"], "handles": ["experiment=detector_handles"]}


def model_config(size: str) -> dict:
    cfg = compose("train", SIZES[size] + ["datamodule=coco"])
    return OmegaConf.to_container(cfg.model, resolve=True)


def cascade_inference(parts: int):
    """(inference call, crops searched) of the two-stage detector on a 256x192 image."""
    every = {"score_threshold": 0.0}
    nets = {size: model_config(size)["net"] for size in ("smoke", "handles")}
    stages = [Detector(build_detector(net), every) for net in nets.values()]
    cascade = CascadeDetector(*stages, margin=nets["handles"]["part_crops"]["margin"],
                              settings={"max_parts": parts, "part_score_threshold": 0.0})
    rgb = np.random.default_rng(0).integers(0, 255, (192, 256, 3), dtype=np.uint8)
    searched = min(parts, int((stages[0].predict(rgb).labels == MOVABLE).sum()))
    return (lambda: cascade.predict(rgb)), searched


class BenchModel(NamedTuple):
    infer: Callable[[], None]            # one image through Detector.predict
    infer_tta: Callable[[], None]        # the same with hflip_tta
    step: Callable[[], None]             # one training step on a batch
    params_m: float                      # parameters, millions
    size: str                            # "WxH"


def prepare(size: str, batch: int) -> BenchModel:
    """The calls and figures of one model."""
    model = model_config(size)
    net = build_detector(model["net"])
    width, height = model["net"]["image_size"]
    rgb = np.random.default_rng(0).integers(0, 255, (height, width, 3), dtype=np.uint8)
    detector = Detector(net, model["net"]["postprocess"])
    mirrored = Detector(net, {**model["net"]["postprocess"], "hflip_tta": True})
    criterion = SetCriterion(**model["loss"])
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4)
    images = torch.rand(batch, 3, height, width)
    boxes = torch.tensor([[0.3, 0.5, 0.3, 0.6], [0.7, 0.5, 0.3, 0.6],
                          [0.42, 0.5, 0.03, 0.15], [0.58, 0.5, 0.03, 0.15]])
    targets = [{"labels": torch.tensor([1, 1, 0, 0]), "boxes": boxes} for _ in range(batch)]

    def infer(predictor=detector):
        net.eval()
        predictor.predict(rgb)

    def step():
        net.train()
        opt.zero_grad()
        criterion(net(images), targets)["loss"].backward()
        opt.step()

    return BenchModel(infer, lambda: infer(mirrored), step,
                      sum(p.numel() for p in net.parameters()) / 1e6, f"{width}x{height}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--parts", type=int, default=4, help="crops the cascade searches")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    models = {size: prepare(size, args.batch) for size in SIZES}
    cascade, crops = cascade_inference(args.parts)
    infer = timed_together({**{size: m.infer for size, m in models.items()}, "cascade": cascade,
                            "smoke_tta": models["smoke"].infer_tta}, args.repeats)
    train = timed_together({size: m.step for size, m in models.items()}, args.repeats)
    results = {size: {"params_M": m.params_m, "size": m.size, "infer_ms": 1e3 * infer[size],
                      "train_img_s": args.batch / train[size]} for size, m in models.items()}
    print(f"detector benchmark ({torch.get_num_threads()} threads, batch {args.batch})")
    for size, r in results.items():
        print(f"  {size:6s} {r['size']:>8s}  {r['params_M']:6.2f} M params  inference "
              f"{r['infer_ms']:8.1f} ms/image  training {r['train_img_s']:6.2f} images/s")
    s = results["smoke"]
    print(f"  cascade (smoke + handles on {crops} crops) inference "
          f"{1e3 * infer['cascade']:8.1f} ms/image")
    for size in ("hires", "paper", "handles"):
        r = results[size]
        print(f"  {size}/smoke: inference {r['infer_ms'] / s['infer_ms']:.1f}x, training "
              f"throughput {r['train_img_s'] / s['train_img_s']:.2f}x, parameters "
              f"{r['params_M'] / s['params_M']:.1f}x")
    print(f"  cascade/smoke: inference {1e3 * infer['cascade'] / s['infer_ms']:.1f}x")
    print(f"  smoke with hflip_tta / smoke: inference "
          f"{1e3 * infer['smoke_tta'] / s['infer_ms']:.1f}x")


if __name__ == "__main__":
    main()
