"""Benchmark: the Vi-TacMan direction estimator on a 4096-point movable part.

Prints the vectorised estimator's time (median of repeated runs) against the same computation
written as plain Python loops (per-point brute-force neighbours, per-point SVD Kabsch, a
per-sample Fréchet iteration), measured in the same run, and the absolute milliseconds against
the 20 ms target (one estimate inside a 50 Hz control tick).
"""

from __future__ import annotations

import numpy as np

from _common import timed, timed_together
from vitacman.direction import VitacmanEstimator, local_transform_samples
from vitacman.geometry import (
    apply_transform,
    direction_at_point,
    fit_vmf,
    joint_transform,
    knn_indices,
)

TARGET_MS = 20.0


def movable_part(n_side: int = 64, noise: float = 2e-4, seed: int = 0):
    """A 0.4 x 0.6 m door of n_side^2 points turned 0.05 rad about its hinge, noisy flow.

    The grid is jittered so that no two neighbours tie in distance: both implementations then
    pick the same neighbourhoods and must agree to rounding.
    """
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(-0.2, 0.2, n_side), np.linspace(-0.3, 0.3, n_side))
    points = np.c_[u.ravel(), v.ravel(), 1.2 + 0.02 * u.ravel()]
    points += rng.normal(0, 1e-3, points.shape)
    T = joint_transform("revolute", [0.0, 1.0, 0.0], [-0.2, 0.0, 1.2], 0.05)
    flow = apply_transform(T, points) - points + rng.normal(0, noise, points.shape)
    grasp = np.array([0.15, 0.0, 1.2])
    return points, flow, grasp


def loop_reference(points: np.ndarray, flow: np.ndarray, grasp: np.ndarray, k: int = 16):
    """The estimator as plain loops: one neighbourhood, one SVD, one direction at a time."""
    dirs = []
    for i in range(len(points)):
        dist = np.sum((points - points[i]) ** 2, axis=1)
        idx = np.argpartition(dist, k - 1)[:k]
        src, dst = points[idx], points[idx] + flow[idx]
        cs, cd = src.mean(0), dst.mean(0)
        U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ D @ U.T
        disp = (R - np.eye(3)) @ grasp + cd - R @ cs
        dirs.append(disp / np.linalg.norm(disp))
    mu = np.sum(dirs, axis=0)
    mu /= np.linalg.norm(mu)
    for _ in range(200):  # Riemannian gradient iteration, one sample at a time
        grad = np.zeros(3)
        for d in dirs:
            c = float(np.clip(mu @ d, -1.0, 1.0))
            perp = d - c * mu
            s = np.linalg.norm(perp)
            if s > 1e-12:
                grad += np.arctan2(s, c) * perp / s
        grad /= len(dirs)
        theta = np.linalg.norm(grad)
        if theta < 1e-10:
            break
        mu = np.cos(theta) * mu + np.sin(theta) * grad / theta
    return mu


def median_ms(fn, repeats: int) -> float:
    return 1e3 * timed(fn, repeats)


def main() -> None:
    points, flow, grasp = movable_part()
    mask = np.ones(len(points), bool)
    estimator = VitacmanEstimator()
    ours = median_ms(lambda: estimator.estimate(points, None, mask, flow, grasp), 30)
    sub = VitacmanEstimator(max_samples=1024)
    ours_sub = median_ms(lambda: sub.estimate(points, None, mask, flow, grasp), 30)
    ref = median_ms(lambda: loop_reference(points, flow, grasp), 2)

    d_ours = estimator.estimate(points, None, mask, flow, grasp).direction
    d_ref = loop_reference(points, flow, grasp)
    agree = np.degrees(np.arccos(np.clip(d_ours @ d_ref, -1.0, 1.0)))

    samples = local_transform_samples(points, flow)
    dirs, _ = direction_at_point(samples.R, samples.t, grasp)
    t_samples = median_ms(lambda: local_transform_samples(points, flow), 30)
    t_vmf = median_ms(lambda: fit_vmf(dirs), 30)

    n = len(points)
    print(f"vitacman estimator, {n}-point movable part, local Kabsch on every point + vMF fit")
    print(f"  vectorised:             {ours:8.2f} ms   (target < {TARGET_MS:.0f} ms: "
          f"{'met' if ours < TARGET_MS else 'NOT met'})")
    print(f"    neighbours + Kabsch:  {t_samples:8.2f} ms")
    print(f"    vMF + Fréchet mean:   {t_vmf:8.2f} ms")
    print(f"  plain-loop reference:   {ref:8.2f} ms")
    print(f"  ratio reference / vectorised: {ref / ours:8.1f}x")
    print(f"  max_samples=1024:       {ours_sub:8.2f} ms   ({ref / ours_sub:.1f}x the reference)")
    print(f"  directions agree to {agree:.2e} deg")

    # the neighbourhood sizes the recipes choose on val (16: the paper's; 128, 512: chosen)
    at_k = timed_together({k: (lambda k=k: VitacmanEstimator(k=k).estimate(
        points, None, mask, flow, grasp)) for k in (16, 128, 512)}, 10)
    search = timed_together({k: (lambda k=k: knn_indices(points, k)) for k in (16, 128, 512)}, 10)
    print("  by k (one fit per point): " + ", ".join(
        f"k={k} {1e3 * t:.1f} ms (x{t / at_k[16]:.2f} k=16; its search {1e3 * search[k]:.1f} ms)"
        for k, t in at_k.items()))
    # three local-fit methods of one part (Ours 128, w/o normal 64, the oracle 16): one search
    ks = (128, 64, 16)

    def own_searches():
        for k in ks:
            VitacmanEstimator(k=k).estimate_many(points, None, mask, flow, [grasp])

    def one_search():
        shared = knn_indices(points, max(ks))
        for k in ks:
            VitacmanEstimator(k=k).estimate_many(points, None, mask, flow, [grasp],
                                                 neighbours=shared)

    three = timed_together({"own": own_searches, "shared": one_search}, 10)
    print(f"  Ours + w/o normal + oracle on one part (k 128, 64, 16): each its own search "
          f"{1e3 * three['own']:.1f} ms, one shared search {1e3 * three['shared']:.1f} ms "
          f"(x{three['own'] / three['shared']:.2f})")


if __name__ == "__main__":
    main()
