"""The demo's report: every stage's tables and plots in `report.md`, and `report.html` with the
images inline (one file to mail around).

Reads what the stages wrote (manifest.json, the CSV logger's metrics.csv, results.json,
table.md, PNG/GIF plots); computes nothing new except the training-curve plot.
"""

from __future__ import annotations

import base64
import csv
import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from omegaconf import OmegaConf

from vitacman.data._atomic import write_bytes_atomic
from vitacman.demo.stages import StageRecord

# The paper's Table (direction errors on its held-out categories, deg, mean +- std).
PAPER_DIRECTION = {"flowbot3d": "13.92 ± 9.45", "normal_only": "12.66 ± 8.25",
                   "no_normal": "10.10 ± 6.57", "vitacman": "8.13 ± 6.54"}
CURVE_KEYS = ("val/loss", "val/angle_deg")


def read_metrics(folder: Path) -> list[dict[str, float]]:
    """Rows of the CSV logger's metrics.csv under a training folder (empty cells dropped).
    A training resumed after a kill logs a new version from the epoch it went on from: its
    rows replace the earlier versions' rows of that epoch and after."""
    files = sorted(folder.glob("csv/version_*/metrics.csv"),
                   key=lambda f: int(f.parent.name.removeprefix("version_")))
    rows: list[dict[str, float]] = []
    for path in files:
        with path.open() as f:
            new = [{k: float(v) for k, v in row.items() if v not in ("", None)}
                   for row in csv.DictReader(f)]
        start = min((r["epoch"] for r in new if "epoch" in r), default=None)
        if start is not None:
            rows = [r for r in rows if r.get("epoch", -1) < start]
        rows += new
    return rows


def last_value(rows: Sequence[Mapping[str, float]], key: str) -> float | None:
    values = [r[key] for r in rows if key in r]
    return values[-1] if values else None


def curves_png(metrics: Mapping[str, list[dict[str, float]]], path: Path) -> Path | None:
    """Validation loss and direction angle per epoch of every trained model."""
    from vitacman.eval.plots import plt, save_png  # the Agg backend, set there

    if not any(metrics.values()):
        return None
    fig, axes = plt.subplots(1, len(CURVE_KEYS), figsize=(4.5 * len(CURVE_KEYS), 3.4))
    for ax, key in zip(axes, CURVE_KEYS, strict=True):
        for model, rows in metrics.items():
            points = [(r["epoch"], r[key]) for r in rows if key in r and "epoch" in r]
            if points:
                ax.plot(*zip(*points, strict=True), marker="o", ms=3, label=model)
        ax.set_xlabel("epoch")
        ax.set_title(key)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return save_png(fig, path, dpi=120)


def _dataset_section(record: StageRecord) -> list[str]:
    manifest = json.loads((record.folder / "manifest.json").read_text())
    counts = manifest["counts"]
    lines = ["| split | views | categories |", "|---|---:|---|"]
    for split, n in counts["by_split"].items():
        cats = ", ".join(sorted(counts["by_split_category"].get(split, {})))
        lines.append(f"| {split} | {n} | {cats} |")
    skipped = manifest["skipped"]["total"]
    lines.append("")
    lines.append(f"{counts['total']} views of {len(manifest['objects'])} objects; "
                 f"{skipped} sampled views skipped (no movable part visible); "
                 f"{manifest['seconds']['per_view']:.2f} s per view.")
    return lines


def _training_section(records: Sequence[StageRecord], root: Path) -> list[str]:
    metrics = {r.name.removeprefix("train_"): read_metrics(r.folder) for r in records}
    lines = ["| model | epochs | val loss | val end-point error | val direction angle (deg) |",
             "|---|---:|---:|---:|---:|"]
    for model, rows in metrics.items():
        cells = [last_value(rows, k) for k in ("epoch", "val/loss", "val/epe", "val/angle_deg")]
        shown = ["–" if c is None else f"{c:.4g}" for c in cells]
        if cells[0] is not None:
            shown[0] = str(int(cells[0]) + 1)
        lines.append(f"| {model} | " + " | ".join(shown) + " |")
    png = curves_png(metrics, root / "training_curves.png")
    if png is not None:
        lines += ["", f"![training curves]({png.name})"]
    lines += ["", "FlowBot3D regresses flow normalised by its largest norm: its loss and "
              "end-point error are in those units, not metres."]
    return lines


def _images(folder: Path, root: Path) -> list[str]:
    return [f"![{p.stem}]({p.relative_to(root)})"
            for p in sorted(folder.glob("*.png")) + sorted(folder.glob("*.gif"))]


def ordering_line(results: Mapping, alpha: float = 0.01) -> str:
    """The methods' order by main-table mean (centroid grasp) and, for the reference against
    each learned or learning-free baseline, whether it is lower with one-sided paired p < alpha."""
    grasp = results["grasps"]["centroid"]
    means = {n: s["mean_deg"] for n, s in grasp["methods"].items() if s.get("n")}
    order = " < ".join(f"{n} {v:.2f}" for n, v in sorted(means.items(), key=lambda kv: kv[1]))
    ref = results.get("reference")
    verdicts = []
    for pair, test in grasp["pairs"].items():
        other = pair.removeprefix(f"{ref}_vs_")
        if other not in PAPER_DIRECTION or test.get("p_t") is None:
            continue  # the oracle and variants of Ours are not baselines
        below = test["p_t"] < alpha
        verdicts.append(f"{ref} {'<' if below else 'not significantly <'} {other} "
                        f"(p = {test['p_t']:.2g})")
    line = f"Ordering shown (main table, mean deg): {order}."
    if verdicts:
        line += f" One-sided paired t-tests at p < {alpha}: " + "; ".join(verdicts) + "."
    return line


def _direction_section(record: StageRecord, root: Path) -> list[str]:
    results = json.loads((record.folder / "results.json").read_text())
    lines = [ordering_line(results), "", (record.folder / "table.md").read_text().strip(), "",
             "The paper's figures on its held-out PartNet-Mobility categories (mean ± std, "
             "deg): " + ", ".join(f"{m} {v}" for m, v in PAPER_DIRECTION.items()) + "."]
    diagnosis = record.folder / "flow_diagnosis.md"
    if diagnosis.is_file():
        lines += ["", diagnosis.read_text().strip()]
    return lines + [""] + _images(record.folder, root)


def _rollout_section(record: StageRecord, root: Path) -> list[str]:
    return [(record.folder / "table.md").read_text().strip(), ""] + _images(record.folder, root)


def report_markdown(root: Path, records: Sequence[StageRecord], demo: Mapping,
                    rollouts: Sequence[str] = ("rollout",)) -> str:
    """The report of a run's stage records; `rollouts`: the names of its rollout stages."""
    by_name = {r.name: r for r in records}
    total = sum(r.seconds for r in records)
    lines = ["# Vi-TacMan demo report", "",
             f"Everything below was computed by this run's stages in `{root}` "
             f"({total / 60:.1f} min of stage time; reused stages show the time they took "
             "when they ran).", "", "## Stages", "",
             "| stage | seconds | reused | command |", "|---|---:|:---:|---|"]
    for r in records:
        lines.append(f"| {r.name} | {r.seconds:.0f} | {'yes' if r.reused else ''} | "
                     f"`{r.command}` |")
    if "dataset" in by_name:
        lines += ["", "## Dataset", "", *_dataset_section(by_name["dataset"])]
    trained = [r for r in records if r.name.startswith("train_")]
    if trained:
        lines += ["", "## Training", "", *_training_section(trained, root)]
    studies = [r for r in records if r.name.startswith("select_")]
    if studies:
        lines += ["", "## Settings chosen on the val split", ""]
        for r in studies:
            lines += [(r.folder / "study.md").read_text().strip(), ""]
    if "direction" in by_name:
        lines += ["", "## Direction estimation (held-out categories)", "",
                  *_direction_section(by_name["direction"], root)]
    if "direction_extra" in by_name:
        lines += ["", f"## {by_name['direction_extra'].title}", "",
                  *_direction_section(by_name["direction_extra"], root)]
    for name in rollouts:
        if name in by_name and not name.startswith("partnet_"):
            lines += ["", f"## {by_name[name].title}", "",
                      *_rollout_section(by_name[name], root)]
    if "partnet_direction" in by_name:
        lines += ["", "## Direction estimation on real PartNet-Mobility objects", "",
                  *_direction_section(by_name["partnet_direction"], root)]
    for name in rollouts:
        if name in by_name and name.startswith("partnet_"):
            lines += ["", f"## {by_name[name].title}", "",
                      *_rollout_section(by_name[name], root)]
    lines += ["", "## Configuration", "", "```yaml",
              OmegaConf.to_yaml({"demo": dict(demo)}).strip(), "```", ""]
    return "\n".join(lines)


def _bold(text: str) -> str:
    """**strong** spans of escaped text."""
    parts = text.split("**")
    if len(parts) % 2 == 0:  # an unpaired marker stays as written
        parts[-2:] = ["**".join(parts[-2:])]
    return "".join(f"<strong>{p}</strong>" if i % 2 else p for i, p in enumerate(parts))


def _inline(text: str) -> str:
    """Escape, then `code` spans and, outside them, **strong** spans."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else _bold(p) for i, p in enumerate(parts))


def _table_html(rows: list[list[str]]) -> str:
    """A pipe table: the first row is the head, a `|---|---:|:---:|` row sets each column's
    alignment (left, right, centre; left where absent)."""
    is_rule = [all(c and set(c) <= set("-:") for c in r) for r in rows]
    rule = next((r for r, rule in zip(rows, is_rule, strict=True) if rule), [])
    align = ["center" if c.startswith(":") and c.endswith(":") else "right" if c.endswith(":")
             else "left" for c in rule]

    def cells(row, tag):
        styles = [f' style="text-align:{a}"' if a != "left" else "" for a in align]
        styles += [""] * (len(row) - len(styles))
        return "".join(f"<{tag}{st}>{_inline(c)}</{tag}>"
                       for c, st in zip(row, styles, strict=False))

    body = [r for r, rule in zip(rows[1:], is_rule[1:], strict=True) if not rule]
    # a table wider than the page scrolls in its own box; the page keeps the window's width
    return ('<div class="wide"><table><tr>' + cells(rows[0], "th") + "</tr>"
            + "".join("<tr>" + cells(r, "td") + "</tr>" for r in body) + "</table></div>")


def markdown_to_html(markdown: str, root: Path) -> str:
    """The subset of Markdown the report uses: headings, pipe tables, images (inlined as data
    URIs), fenced code and paragraphs."""
    out, table, code = [], [], None
    for line in markdown.splitlines() + [""]:
        if code is not None:
            if line.startswith("```"):
                out.append("<pre>" + html.escape("\n".join(code)) + "</pre>")
                code = None
            else:
                code.append(line)
            continue
        if line.startswith("|"):
            table.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        if table:
            out.append(_table_html(table))
            table = []
        if line.startswith("```"):
            code = []
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif line.startswith("![") and line.endswith(")"):
            alt, src = line[2:-1].split("](", 1)
            path = root / src
            mime = "image/gif" if path.suffix == ".gif" else "image/png"
            data = base64.b64encode(path.read_bytes()).decode() if path.is_file() else ""
            out.append(f'<p><img alt="{html.escape(alt)}" src="data:{mime};base64,{data}" '
                       'style="max-width:100%"></p>')
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
             ".wide{overflow-x:auto}table{border-collapse:collapse;margin:1em 0}"
             "td,th{border:1px solid #bbb;"
             "padding:3px 8px;text-align:left;vertical-align:top}code{font-size:85%}"
             "td code{overflow-wrap:anywhere}pre{background:#f4f4f4;"
             "padding:1em;overflow:auto}")
    return ("<!doctype html><html><head><meta charset='utf-8'><title>Vi-TacMan demo report"
            f"</title><style>{style}</style></head><body>" + "\n".join(out) + "</body></html>")


def write_report(root: Path, records: Sequence[StageRecord], demo: Mapping,
                 rollouts: Sequence[str] = ("rollout",)) -> tuple[Path, Path]:
    """report.md and report.html in `root` (atomic writes)."""
    markdown = report_markdown(root, records, demo, rollouts)
    md = write_bytes_atomic(root / "report.md", markdown.encode())
    page = write_bytes_atomic(root / "report.html", markdown_to_html(markdown, root).encode())
    return md, page
