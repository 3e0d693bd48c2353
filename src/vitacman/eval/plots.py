"""Plots of the evaluations: violins of per-sample angle errors (the paper's direction figure),
success rates with confidence bands; PNGs written atomically."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vitacman.data._atomic import write_bytes_atomic  # noqa: E402
from vitacman.eval.stats import stars  # noqa: E402


def save_png(fig, path: Path, dpi: int = 150) -> Path:
    """Lay out, write `fig` as a PNG to a temporary name then rename, and close it."""
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=dpi)
    plt.close(fig)
    return write_bytes_atomic(path, png.getvalue())


def violin_plot(errors: dict[str, np.ndarray], reference: str | None, p_values: dict[str, float],
                path: Path, title: str = "") -> Path:
    """One violin per method (KDE outline, white median dot, thick IQR bar, whiskers to
    1.5 IQR beyond the quartiles) and significance stars of `reference` against each other
    method (p_values: method -> one-sided p). Written to a temporary name, then renamed."""
    names = [m for m in errors if len(errors[m])]
    data = [np.asarray(errors[m], float) for m in names]
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(names), 4.2))
    if data:
        parts = ax.violinplot(data, showextrema=False, widths=0.8)
        for body in parts["bodies"]:
            body.set_facecolor("#7aa6c2")
            body.set_edgecolor("#2f4f63")
            body.set_alpha(0.85)
        for i, e in enumerate(data, start=1):
            q25, q50, q75 = np.percentile(e, [25, 50, 75])
            iqr = q75 - q25
            lo = e[e >= q25 - 1.5 * iqr].min()
            hi = e[e <= q75 + 1.5 * iqr].max()
            ax.vlines(i, lo, hi, color="#1b1b1b", lw=1.2)
            ax.vlines(i, q25, q75, color="#1b1b1b", lw=6)
            ax.scatter([i], [q50], color="white", s=22, zorder=3, edgecolors="#1b1b1b")
        top = max(float(np.percentile(e, 99)) for e in data)
        if reference in names:
            r = names.index(reference) + 1
            for k, m in enumerate(n for n in names if n != reference):
                j = names.index(m) + 1
                y = top * (1.05 + 0.09 * k)
                ax.plot([j, j, r, r], [y, y * 1.02, y * 1.02, y], color="#1b1b1b", lw=0.8)
                ax.text((j + r) / 2, y * 1.025, stars(p_values.get(m)), ha="center",
                        va="bottom", fontsize=9)
    ax.set_xticks(range(1, len(names) + 1), names, rotation=15)
    ax.set_ylabel("angle error (deg)")
    ax.set_ylim(bottom=0)
    ax.set_title(title)
    return save_png(fig, path)


def success_rate_plot(curves: dict[str, dict[str, np.ndarray]], path: Path,
                      xlabel: str = "initial direction error (deg)", title: str = "") -> Path:
    """Success rate against a binned quantity, one line per series with its confidence band.

    curves: name -> {"x" (B,), "rate" (B,), "low" (B,), "high" (B,), "n" (B,)}; bins with
    n = 0 are left out. Written to a temporary name, then renamed."""
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    for name, c in curves.items():
        keep = np.asarray(c["n"]) > 0
        x = np.asarray(c["x"], float)[keep]
        line, = ax.plot(x, np.asarray(c["rate"], float)[keep], marker="o", label=name)
        ax.fill_between(x, np.asarray(c["low"], float)[keep], np.asarray(c["high"], float)[keep],
                        color=line.get_color(), alpha=0.15, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=8)
    ax.set_title(title)
    return save_png(fig, path)


def scatter_panels(series: dict[str, tuple[np.ndarray, np.ndarray]], path: Path, xlabel: str,
                   ylabel: str, title: str = "", ylim: tuple[float, float] | None = None,
                   y_max: float = np.inf, hline: float | None = None, diagonal: bool = False,
                   jitter: float = 0.0) -> Path:
    """One scatter panel per series, name -> (x (S,), y (S,)), sharing the y axis: y clipped at
    `y_max`, a dashed line at y = `hline` or along y = x (`diagonal`), x jittered by up to
    +-`jitter` (seeded; separates equal values). Written to a temporary name, then renamed."""
    names = list(series) or [""]
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names) + 0.6, 3.4), sharey=True,
                             squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        x, y = (np.asarray(a, float) for a in series.get(name, (np.zeros(0), np.zeros(0))))
        shift = np.random.default_rng(0).uniform(-jitter, jitter, len(x)) if jitter else 0.0
        ax.scatter(x + shift, np.minimum(y, y_max), s=10, alpha=0.5)
        if hline is not None:
            ax.axhline(hline, color="k", lw=0.8, ls="--")
        if diagonal:
            top = max(float(np.nanmax(x, initial=1.0)), float(np.nanmax(y, initial=1.0)))
            ax.plot([0, top], [0, top], color="k", lw=0.8, ls="--")
        ax.set_title(f"{name} (n={len(x)})", fontsize=9)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(ylabel)
    if ylim is not None:
        axes[0][0].set_ylim(*ylim)
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def opening_scatter_plot(series: dict[str, tuple[np.ndarray, np.ndarray]], path: Path,
                         xlabel: str = "initial direction error (deg)", title: str = "") -> Path:
    """The final opening (a fraction of the success target; 1 = success) against a quantity,
    one panel per series: name -> (x (S,), opening (S,))."""
    return scatter_panels(series, path, xlabel, "final opening / target", title,
                          ylim=(-0.05, 1.08), y_max=1.0, hline=1.0, jitter=1.5)


def binned_error_plot(series: dict[str, tuple[np.ndarray, np.ndarray]], bins, path: Path,
                      xlabel: str, title: str = "") -> Path:
    """One panel per method: its errors (deg) binned by a quantity (a box per bin: median,
    IQR, whiskers to the 5th and 95th percentiles) with n above each bin.

    series: name -> (x (S,), errors (S,)); bins: the B + 1 bin edges. Written to a temporary
    name, then renamed."""
    edges = np.asarray(bins, float)
    names = list(series) or [""]
    fig, axes = plt.subplots(1, len(names), figsize=(2.8 * len(names) + 0.6, 3.6), sharey=True,
                             squeeze=False)
    labels = [f"{lo:.0f}–{hi:.0f}" for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    top = max([float(np.max(e)) for _, e in series.values() if len(e)] or [1.0])
    for ax, name in zip(axes[0], names, strict=True):
        x, e = series.get(name, (np.zeros(0), np.zeros(0)))
        x, e = np.asarray(x, float), np.asarray(e, float)
        which = np.digitize(x, edges[1:-1])  # bin index of each sample
        groups = [e[which == b] for b in range(len(labels))]
        filled = [b for b, g in enumerate(groups) if len(g)]
        if filled:
            ax.boxplot([groups[b] for b in filled], positions=filled, widths=0.6,
                       whis=(5, 95), showfliers=False)
        for b, g in enumerate(groups):
            ax.text(b, top * 1.02, f"n={len(g)}", ha="center", va="bottom", fontsize=7)
        ax.set_xticks(range(len(labels)), labels, rotation=45, fontsize=8)
        ax.set_xlim(-0.6, len(labels) - 0.4)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("angle error (deg)")
    axes[0][0].set_ylim(0, top * 1.12)
    fig.supxlabel(xlabel, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_png(fig, path, dpi=120)
