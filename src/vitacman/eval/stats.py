"""Summary statistics of angle errors and paired significance tests between methods."""

from __future__ import annotations

import numpy as np
from scipy import stats


def summarize(errors_deg: np.ndarray) -> dict:
    """n, mean, std (ddof=1), median, IQR (q25, q75) and the fractions under 10/20/30 deg."""
    e = np.asarray(errors_deg, dtype=np.float64)
    if e.size == 0:
        return {"n": 0}
    q25, q50, q75 = np.percentile(e, [25, 50, 75])
    return {
        "n": int(e.size),
        "mean_deg": float(e.mean()),
        "std_deg": float(e.std(ddof=1)) if e.size > 1 else 0.0,
        "median_deg": float(q50),
        "q25_deg": float(q25),
        "q75_deg": float(q75),
        "iqr_deg": float(q75 - q25),
        **{f"under_{t}_deg": float((e < t).mean()) for t in (10, 20, 30)},
    }


def paired_test(ours: np.ndarray, baseline: np.ndarray, confidence: float = 0.95) -> dict:
    """One-sided paired tests that `ours` has smaller errors than `baseline` (same samples).

    t: scipy's ttest_rel(ours, baseline, alternative="less"); Wilcoxon signed-rank, also
    one-sided; the mean difference ours - baseline with its two-sided t confidence interval.
    Identical errors on every sample give p = 1 (no evidence), not scipy's nan.
    """
    a, b = np.asarray(ours, np.float64), np.asarray(baseline, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired_test needs the same samples: {a.shape} vs {b.shape}")
    n = a.size
    if n < 2:
        return {"n": n, "t": None, "p_t": None, "p_wilcoxon": None, "mean_diff_deg": None,
                "ci_low_deg": None, "ci_high_deg": None}
    d = a - b
    if not d.any():  # identical errors: no evidence that ours is smaller (scipy gives nan)
        return {"n": int(n), "t": 0.0, "p_t": 1.0, "p_wilcoxon": 1.0, "mean_diff_deg": 0.0,
                "ci_low_deg": 0.0, "ci_high_deg": 0.0}
    t = stats.ttest_rel(a, b, alternative="less")
    nonzero = d[d != 0]
    p_w = (float(stats.wilcoxon(a, b, alternative="less").pvalue) if nonzero.size else 1.0)
    sem = d.std(ddof=1) / np.sqrt(n)
    half = stats.t.ppf(0.5 + confidence / 2, n - 1) * sem
    return {
        "n": int(n),
        "t": float(t.statistic),
        "p_t": float(t.pvalue),
        "p_wilcoxon": p_w,
        "mean_diff_deg": float(d.mean()),
        "ci_low_deg": float(d.mean() - half),
        "ci_high_deg": float(d.mean() + half),
    }


def stars(p: float | None) -> str:
    """The paper's significance marks: **** p < 1e-4, *** < 1e-3, ** < 1e-2, * < 0.05, else ns."""
    if p is None or not np.isfinite(p):
        return "n/a"
    for threshold, mark in ((1e-4, "****"), (1e-3, "***"), (1e-2, "**"), (0.05, "*")):
        if p < threshold:
            return mark
    return "ns"


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (low, high) of a binomial success rate; (0, 1) when n = 0."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: successes {successes} outside [0, {n}]")
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))
