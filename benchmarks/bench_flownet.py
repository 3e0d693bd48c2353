"""Benchmark: the PointNet++ flow net on this machine, tiny (experiment=flownet_smoke) vs the
published size (conf/model/flownet.yaml).

Prints, for an 8192-point cloud: inference milliseconds (batch 1, median of repeats) and the
peak memory of that forward pass over what was held before it (GPU: the allocator's peak; CPU:
the C heap sampled around every module), training samples per
second (forward + backward + AdamW on batches of `--batch` clouds, 8192 points each unless
`--points`), and the ratios published/tiny; plus the vectorised ball query against a
brute-force per-centroid loop on the same cloud, and the smoke training step
(experiment=flownet_smoke: 1024 points, batch 8) with 1 against 2 intra-op threads (wall and
process CPU seconds), measured in the same run, and the share of that step spent in each
point operation; one pass of the tiny net at 1024 and 8192 points, and 256 clouds in one
batch against batches of `BATCH_CLOUDS` (the flow predictor's).

    python benchmarks/bench_flownet.py [--points 8192] [--batch 4] [--threads N]
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time

import torch

from _common import timed, timed_together
from vitacman.config import compose
from vitacman.models import flow_predictor
from vitacman.models.flownet import build_flownet
from vitacman.models.losses import vitacman_flow_loss
from vitacman.models.pointnet2 import ball_query, farthest_point_sample, gather_points


def net_config(size: str) -> dict:
    from omegaconf import OmegaConf

    overrides = ["experiment=flownet_smoke"] if size == "tiny" else []
    return OmegaConf.to_container(compose("train", overrides).model.net, resolve=True)


def cloud(batch: int, n: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    points = torch.rand(batch, n, 3, generator=g) * torch.tensor([0.8, 0.8, 0.4]) + 1.0
    normals = torch.nn.functional.normalize(torch.randn(batch, n, 3, generator=g), dim=-1)
    mask = (points[..., 0] > 1.4).float()
    flow = 0.01 * torch.randn(batch, n, 3, generator=g) * mask[..., None]
    return points, normals, mask, flow



def inference_ms(size: str, n: int, repeats: int) -> float:
    net = build_flownet(net_config(size)).eval()
    points, normals, mask, _ = cloud(1, n)
    with torch.no_grad():
        return 1e3 * timed(lambda: net(points, normals, mask), repeats)


def training_step(size: str, n: int, batch: int):
    """One forward + backward + AdamW step on a fixed batch (a closure)."""
    net = build_flownet(net_config(size)).train()
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
    points, normals, mask, flow = cloud(batch, n)

    def step():
        loss = vitacman_flow_loss(net(points, normals, mask), flow)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step


def clouds_in_batches(n_clouds: int, repeats: int) -> tuple[float, float]:
    """Seconds for n_clouds clouds of 1024 points through the tiny net: as one batch, and in
    batches of `flow_predictor.BATCH_CLOUDS` (what `network_flow` does), timed in turn."""
    net = build_flownet(net_config("tiny")).eval()
    points, normals, mask, _ = cloud(n_clouds, 1024)
    step = flow_predictor.BATCH_CLOUDS

    def batches(size):
        with torch.no_grad():
            for i in range(0, n_clouds, size):
                net(points[i:i + size], normals[i:i + size], mask[i:i + size])

    t = timed_together({"one": lambda: batches(n_clouds), "batched": lambda: batches(step)},
                       max(1, repeats // 2))
    return t["one"], t["batched"]


def train_samples_per_s(size: str, n: int, batch: int, steps: int) -> float:
    return batch / timed(training_step(size, n, batch), steps)


def smoke_step_seconds(threads: int, repeats: int) -> tuple[float, float]:
    """(wall, process CPU) seconds of one smoke training step with `threads` threads."""
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    step = training_step("tiny", 1024, 8)
    step()
    walls, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        step()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    torch.set_num_threads(before)
    return statistics.median(walls), statistics.median(cpus)


def point_op_share(repeats: int) -> dict[str, float]:
    """Share of the smoke training step's wall time (1 thread) spent in each point operation
    (farthest point sampling, ball query, 3-NN interpolation), timed by wrapping them."""
    import vitacman.models.pointnet2 as pn

    spent = {"farthest_point_sample": 0.0, "ball_query": 0.0, "three_interpolate": 0.0}
    originals = {name: getattr(pn, name) for name in spent}

    def wrapped(name):
        def call(*args, **kwargs):
            t = time.perf_counter()
            out = originals[name](*args, **kwargs)
            spent[name] += time.perf_counter() - t
            return out
        return call

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    step = training_step("tiny", 1024, 8)
    step()
    try:
        for name in spent:
            setattr(pn, name, wrapped(name))
        start = time.perf_counter()
        for _ in range(repeats):
            step()
        total = time.perf_counter() - start
    finally:
        for name, fn in originals.items():
            setattr(pn, name, fn)
        torch.set_num_threads(before)
    return {name: t / total for name, t in spent.items()}


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def _heap_bytes() -> int:
    """Bytes the C heap holds now (glibc mallinfo2: in-use arena + mmapped blocks)."""
    libc = ctypes.CDLL(None)
    libc.mallinfo2.restype = _MallInfo2
    info = libc.mallinfo2()
    return info.uordblks + info.hblkhd


def peak_memory_mib(size: str, n: int) -> float:
    """Peak memory of one batch-1 forward above what was held before it: the CUDA allocator's
    peak on a GPU; on CPU the C heap (glibc) sampled before and after every module's forward
    (the big transients, the centroid-to-point distance matrices, are alive then)."""
    if torch.cuda.is_available():
        net = build_flownet(net_config(size)).cuda().eval()
        points, normals, mask, _ = (x.cuda() for x in cloud(1, n))
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
        with torch.no_grad():
            net(points, normals, mask)
        return (torch.cuda.max_memory_allocated() - base) / 2**20
    net = build_flownet(net_config(size)).eval()
    points, normals, mask, _ = cloud(1, n)
    samples = []
    hooks = [m.register_forward_hook(lambda *_: samples.append(_heap_bytes()))
             for m in net.modules()]
    hooks += [m.register_forward_pre_hook(lambda *_: samples.append(_heap_bytes()))
              for m in net.modules()]
    base = _heap_bytes()
    with torch.no_grad():
        net(points, normals, mask)
    for h in hooks:
        h.remove()
    return (max(samples) - base) / 2**20


def ball_query_loop(xyz, centroids, radius, nsample):
    """Brute force: one centroid at a time, Python loop."""
    out = torch.empty(*centroids.shape[:2], nsample, dtype=torch.long)
    for b in range(xyz.shape[0]):
        for s in range(centroids.shape[1]):
            d = ((xyz[b] - centroids[b, s]) ** 2).sum(-1)
            inside = torch.nonzero(d <= radius * radius).flatten()[:nsample]
            out[b, s, : len(inside)] = inside
            out[b, s, len(inside):] = inside[0]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=8192)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    n = args.points
    print(f"flow net, {n}-point clouds, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads, {'cuda' if torch.cuda.is_available() else 'cpu'}")
    results = {}
    for size in ("tiny", "published"):
        params = sum(p.numel() for p in build_flownet(net_config(size)).parameters())
        ms = inference_ms(size, n, args.repeats)
        sps = train_samples_per_s(size, n, args.batch, max(2, args.repeats // 2))
        mem = peak_memory_mib(size, n)
        results[size] = (ms, sps, mem)
        print(f"  {size:9s} {params / 1e6:6.2f} M params  inference {ms:8.1f} ms/cloud  "
              f"training {sps:6.2f} samples/s (batch {args.batch})  peak memory {mem:7.1f} MiB")
    tiny = build_flownet(net_config("tiny")).eval()
    inputs = {n_: cloud(1, n_)[:3] for n_ in (1024, 8192)}
    with torch.no_grad():
        one_pass = timed_together({n_: (lambda x=x: tiny(*x)) for n_, x in inputs.items()},
                                  args.repeats)
    print("  tiny net, one pass of one cloud: " + ", ".join(
        f"{n_} points {1e3 * t:.0f} ms" for n_, t in one_pass.items()))
    many, batched = clouds_in_batches(256, args.repeats)
    print(f"  256 clouds of 1024 points (a view's 8 deals): one batch {many:.2f} s, batches of "
          f"{flow_predictor.BATCH_CLOUDS} {batched:.2f} s (x{many / batched:.2f})")
    (t_ms, t_sps, t_mem), (p_ms, p_sps, p_mem) = results["tiny"], results["published"]
    print(f"  published / tiny: inference x{p_ms / t_ms:.2f}, training throughput "
          f"x{p_sps / t_sps:.2f}, memory x{p_mem / max(t_mem, 1e-9):.2f}")

    xyz = cloud(1, n)[0]
    centroids = gather_points(xyz, farthest_point_sample(xyz, n // 4))
    fast = timed(lambda: ball_query(xyz, centroids, 0.1, 32), args.repeats)
    sub = centroids[:, :256]
    slow = timed(lambda: ball_query_loop(xyz, sub, 0.1, 32), 1) * centroids.shape[1] / 256
    assert torch.equal(ball_query(xyz, sub, 0.1, 32), ball_query_loop(xyz, sub, 0.1, 32))
    print(f"  ball query ({n // 4} centroids, r 0.1, 32 nbrs): vectorised {1e3 * fast:.1f} ms, "
          f"per-centroid loop {1e3 * slow:.0f} ms (extrapolated from 256): x{slow / fast:.0f}")

    (w1, c1), (w2, c2) = (smoke_step_seconds(t, args.repeats) for t in (1, 2))
    print(f"  smoke training step (1024 points, batch 8): 1 thread {w1:.3f} s wall "
          f"({c1:.3f} s CPU), 2 threads {w2:.3f} s wall ({c2:.3f} s CPU): "
          f"2 threads x{w1 / w2:.2f} the speed of 1, x{c2 / c1:.2f} the CPU")
    share = point_op_share(args.repeats)
    print("  smoke training step, 1 thread, share of wall time: "
          + ", ".join(f"{name} {100 * v:.0f}%" for name, v in share.items())
          + f"; all point operations {100 * sum(share.values()):.0f}%, the rest (shared MLPs, "
          "batch norm, backward) "
          f"{100 * (1 - sum(share.values())):.0f}%")


if __name__ == "__main__":
    main()
