"""Benchmark: the part detector on this machine, CPU scale (experiment=detector_smoke: 256x192,
6-block 192-wide ViT/16 beside a conv spatial prior, dense proposals, 3 decoder layers, 50
queries), the same at 512x384 with the ViT on a 256x192 copy (experiment=detector_hires) and
the paper's model (model=detector: ViT-S/16 at 512x384, 6 decoder layers), and the two-stage
detector (smoke's model on the image, experiment=detector_handles' on 192x192 crops of the
`--parts` best movable parts).

Prints inference milliseconds per image (batch 1, median of repeats, including
post-processing), training images per second (forward + set loss with Hungarian matching +
backward + AdamW on batches of `--batch` images with 4 boxes each), parameter counts, and the
ratios hires/smoke, paper/smoke and cascade/smoke measured in the same run.

    python benchmarks/bench_detector.py [--batch 2] [--repeats 5] [--threads N] [--parts 4]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from omegaconf import OmegaConf

from _common import timed
from vitacman.config import compose
from vitacman.models.detector.cascade import CascadeDetector
from vitacman.models.detector.losses import SetCriterion
from vitacman.models.detector.net import build_detector
from vitacman.models.detector.predictor import Detector

SIZES = {"smoke": ["experiment=detector_smoke"], "hires": ["experiment=detector_hires"],
         "paper": ["model=detector"], "handles": ["experiment=detector_handles"]}


def model_config(size: str) -> dict:
    cfg = compose("train", SIZES[size] + ["datamodule=coco"])
    return OmegaConf.to_container(cfg.model, resolve=True)


def measure_cascade(parts: int, repeats: int) -> dict:
    """Inference ms per 256x192 image of the two-stage detector searching `parts` crops."""
    every = {"score_threshold": 0.0}
    stages = [Detector(build_detector(model_config(size)["net"]), every)
              for size in ("smoke", "handles")]
    cascade = CascadeDetector(*stages, margin=0.15,
                              settings={"max_parts": parts, "part_score_threshold": 0.0})
    rgb = np.random.default_rng(0).integers(0, 255, (192, 256, 3), dtype=np.uint8)
    found = stages[0].predict(rgb)
    searched = min(parts, int((found.labels == 2).sum()))
    return {"infer_ms": 1e3 * timed(lambda: cascade.predict(rgb), repeats), "crops": searched}


def measure(size: str, batch: int, repeats: int) -> dict:
    model = model_config(size)
    net = build_detector(model["net"])
    width, height = model["net"]["image_size"]
    rgb = np.random.default_rng(0).integers(0, 255, (height, width, 3), dtype=np.uint8)
    detector = Detector(net, model["net"]["postprocess"])
    infer = timed(lambda: detector.predict(rgb), repeats)

    net.train()
    criterion = SetCriterion(**model["loss"])
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4)
    images = torch.rand(batch, 3, height, width)
    boxes = torch.tensor([[0.3, 0.5, 0.3, 0.6], [0.7, 0.5, 0.3, 0.6],
                          [0.42, 0.5, 0.03, 0.15], [0.58, 0.5, 0.03, 0.15]])
    targets = [{"labels": torch.tensor([1, 1, 0, 0]), "boxes": boxes} for _ in range(batch)]

    def step():
        opt.zero_grad()
        criterion(net(images), targets)["loss"].backward()
        opt.step()

    train = timed(step, repeats)
    return {"params_M": sum(p.numel() for p in net.parameters()) / 1e6,
            "infer_ms": 1e3 * infer, "train_img_s": batch / train,
            "size": f"{width}x{height}"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--parts", type=int, default=4, help="crops the cascade searches")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    results = {size: measure(size, args.batch, args.repeats) for size in SIZES}
    cascade = measure_cascade(args.parts, args.repeats)
    print(f"detector benchmark ({torch.get_num_threads()} threads, batch {args.batch})")
    for size, r in results.items():
        print(f"  {size:6s} {r['size']:>8s}  {r['params_M']:6.2f} M params  inference "
              f"{r['infer_ms']:8.1f} ms/image  training {r['train_img_s']:6.2f} images/s")
    s = results["smoke"]
    print(f"  cascade (smoke + handles on {cascade['crops']} crops) inference "
          f"{cascade['infer_ms']:8.1f} ms/image")
    for size in ("hires", "paper", "handles"):
        r = results[size]
        print(f"  {size}/smoke: inference {r['infer_ms'] / s['infer_ms']:.1f}x, training "
              f"throughput {r['train_img_s'] / s['train_img_s']:.2f}x, parameters "
              f"{r['params_M'] / s['params_M']:.1f}x")
    print(f"  cascade/smoke: inference {cascade['infer_ms'] / s['infer_ms']:.1f}x")


if __name__ == "__main__":
    main()
