"""What a learned flow gets wrong on a part, measured against the ground-truth flow on the same
points (`eval.diagnose_flow=true` of the direction benchmark).

Per (sample, network method), over the part's points whose true flow is not zero:
  angle_deg        median per-point angle between predicted and true flow
  mean_angle_deg   angle between the mean predicted and the mean true flow vector
  magnitude_ratio  median |predicted| / |true|, point by point (1: the right size)
  profile_corr     correlation of |predicted| with |true| over the points: a hinge's flow
                   grows with the distance to the axis, a slider's is flat (nan when either
                   is constant)
  nonrigid         RMS residual of one rigid (Kabsch) fit of the predicted flow over the whole
                   part, over the RMS predicted flow (0: a rigid motion, as the truth is)
  lever_m          RMS distance of the part's points from the grasp point: how far the local
                   fits are carried
  camera_tilt_deg  how far the mean predicted flow is turned from the mean true flow towards
                   the camera (negative: away from it), in the plane of the true flow and the
                   line from the grasp point to the camera; the frame is the camera's (camera
                   at the origin); nan when the camera lies along the true flow. A net that
                   falls back on "the part comes towards the viewer" tilts positive.
  normal_agreement cosine of the part's mean surface normal (the net's normal input) with the
                   mean true flow: +1 when the visible face looks the way the part opens (a
                   closed front), negative when it looks against it (e.g. the inner face of a
                   lowered flap door); nan without normals
  axis_angle_deg   (revolute) angle between the rotation axis of the whole-part rigid fit of
                   the predicted flow and the true joint axis, as lines (0-90)
  axis_side        (revolute) where that axis lands: the cosine, across the true axis, between
                   the directions from the part's centroid to the true axis and to the fitted
                   one: +1 the hinge on the right edge, -1 on the opposite edge (a top hinge
                   read as a bottom one); nan for a slider or a fit with no rotation

And of the estimate at the centroid (`estimate_stats`; Kabsch methods, nan for the others):
  kappa            the concentration of the vMF fitted to the per-fit directions d_i
  opposite_share   the share of the d_i (one per local fit: the vMF's samples) pointing
                   against the true direction: 0 for a clean estimate, about 0.5 for samples
                   split between the two ways (bimodal), 1 for a clean flip (the whole field
                   reversed)

Per-sample rows (`per_sample_rows`, the run's `flow_per_sample.csv`) put each sample's
statistics beside its direction error and its joint state (`open_fraction`: how far the part
is open, 0 closed, 1 at its far limit); `large_error_summary` asks of the estimates more than
`LARGE_ERROR_DEG` off whether the net's mean flow was already more than `FLOW_WRONG_DEG` off
(the error is in the flow) or not (the estimator made it).
The mask is not diagnosed: the benchmark feeds the nets the ground-truth part mask and their
flow is zero off it (`mask_output`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping

import numpy as np

from vitacman.geometry import closed_limit, kabsch_flow

AXIS_STATS = ("axis_angle_deg", "axis_side")  # `axis_stats`'s, of hinged parts
STATS = ("angle_deg", "mean_angle_deg", "magnitude_ratio", "profile_corr", "nonrigid",
         "lever_m", "camera_tilt_deg", "normal_agreement", *AXIS_STATS)
ESTIMATE_STATS = ("kappa", "opposite_share")
BIMODAL_SHARE = (0.2, 0.8)  # opposite_share in this range: the samples point both ways
LARGE_ERROR_DEG = 60.0   # a direction estimate this far off is a failure for the controller
FLIP_DEG = 90.0          # an estimate this far off points against the truth: a flip
FLIP_VIEW_BINS = (0.0, 45.0, 60.0, 75.0, 180.0)   # view angle at the centroid (deg)
FLIP_OPEN_BINS = (0.0, 0.15, 0.3, 1.0001)         # open_fraction
FLOW_WRONG_DEG = 30.0    # a mean flow this far off the true one already points elsewhere


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 (a * b).sum(-1)))


def camera_tilt_deg(predicted_mean: np.ndarray, true_mean: np.ndarray,
                    grasp: np.ndarray) -> float:
    """Signed angle (deg) of predicted_mean (3,) from true_mean (3,) towards the camera at the
    origin, seen from grasp (3,) (module docstring); nan when the camera lies along true_mean."""
    t = true_mean / np.linalg.norm(true_mean)
    to_camera = -grasp / np.linalg.norm(grasp)
    across = to_camera - (to_camera @ t) * t
    if np.linalg.norm(across) < 1e-9:
        return float("nan")
    across /= np.linalg.norm(across)
    return float(np.degrees(np.arctan2(predicted_mean @ across, predicted_mean @ t)))


def fitted_axis(R: np.ndarray, shift: np.ndarray, min_angle: float = 1e-6
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """The screw axis of the rigid motion p -> R p + shift: (unit direction (3,), its point
    nearest the origin (3,)); None when R turns by less than min_angle rad."""
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    if np.linalg.norm(w) < np.sin(min_angle):
        return None
    a = w / np.linalg.norm(w)
    point = np.linalg.lstsq(np.eye(3) - R, shift - (shift @ a) * a, rcond=None)[0]
    return a, point - (point @ a) * a


def axis_stats(points: np.ndarray, R: np.ndarray, shift: np.ndarray, axis: np.ndarray,
               origin: np.ndarray) -> dict[str, float]:
    """axis_angle_deg and axis_side (module docstring) of the fit (R, shift) of points (N, 3)
    against the true joint axis (3,) through origin (3,); nan when the fit does not turn."""
    fit = fitted_axis(R, shift)
    if fit is None:
        return dict.fromkeys(AXIS_STATS, float("nan"))
    a, point = fit
    t = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    centre = points.mean(0)

    def across(line_point, direction):  # centroid -> the line's nearest point, across t
        v = line_point + ((centre - line_point) @ direction) * direction - centre
        return v - (v @ t) * t

    to_true, to_fit = across(np.asarray(origin, np.float64), t), across(point, a)
    norms = np.linalg.norm(to_true) * np.linalg.norm(to_fit)
    return {"axis_angle_deg": float(np.degrees(np.arccos(min(1.0, abs(float(a @ t)))))),
            "axis_side": float(to_true @ to_fit / norms) if norms > 1e-12 else float("nan")}


def flow_stats(points: np.ndarray, predicted: np.ndarray, truth: np.ndarray,
               grasp: np.ndarray, normals: np.ndarray | None = None,
               joint: tuple[np.ndarray, np.ndarray] | None = None,
               min_flow: float = 1e-9) -> dict[str, float]:
    """The statistics above for one part: points, predicted, truth, normals (N, 3), grasp (3,)
    and, for a revolute part, joint = (axis (3,), origin (3,)), all in the camera frame. All
    nan when no point moves in the truth."""
    p, f, t, g = (np.asarray(a, np.float64) for a in (points, predicted, truth, grasp))
    t_norm, f_norm = np.linalg.norm(t, axis=1), np.linalg.norm(f, axis=1)
    moving = t_norm > min_flow
    if moving.sum() < 3:
        return dict.fromkeys(STATS, float("nan"))
    p, f, t, t_norm, f_norm = p[moving], f[moving], t[moving], t_norm[moving], f_norm[moving]
    fit = kabsch_flow(p[None], f[None])
    R, shift = np.asarray(fit.R[0], np.float64), np.asarray(fit.t[0], np.float64)
    residual = p @ R.T + shift - (p + f)
    rms_flow = np.sqrt((f_norm ** 2).mean())
    corr = (float(np.corrcoef(f_norm, t_norm)[0, 1])
            if f_norm.std() > 0 and t_norm.std() > 0 else float("nan"))
    f_mean, t_mean = f.mean(0), t.mean(0)
    agreement = float("nan")
    if normals is not None:
        n_mean = np.asarray(normals, np.float64)[moving].mean(0)
        if np.linalg.norm(n_mean) > 0:
            agreement = float(n_mean @ t_mean / (np.linalg.norm(n_mean) * np.linalg.norm(t_mean)))
    axes = (axis_stats(p, R, shift, *joint) if joint is not None
            else dict.fromkeys(AXIS_STATS, float("nan")))
    return {
        "angle_deg": float(np.median(_angles_deg(f, t))),
        "mean_angle_deg": float(_angles_deg(f_mean, t_mean)),
        "magnitude_ratio": float(np.median(f_norm / t_norm)),
        "profile_corr": corr,
        "nonrigid": float(np.sqrt((residual ** 2).sum(1).mean()) / rms_flow)
        if rms_flow > 0 else float("nan"),
        "lever_m": float(np.sqrt(((p - g) ** 2).sum(1).mean())),
        "camera_tilt_deg": camera_tilt_deg(f_mean, t_mean, g),
        "normal_agreement": agreement,
        **axes,
    }


def open_fraction(qpos: float, limits: np.ndarray) -> float:
    """How far a joint at qpos is open within limits (2,): 0 at the closed limit (the one
    nearer 0, `closed_limit`), 1 at the other; nan for an empty range."""
    lower, upper = (float(v) for v in limits)
    if upper <= lower:
        return float("nan")
    closed = float(closed_limit(lower, upper))
    return abs(float(qpos) - closed) / (upper - lower)


def estimate_stats(info: Mapping, truth: np.ndarray) -> dict[str, float]:
    """kappa and opposite_share (module docstring) of one estimate's info, against the true
    direction (3,); nan where the estimator has no direction samples."""
    samples = info.get("samples")
    if samples is None or not len(samples):
        return dict.fromkeys(ESTIMATE_STATS, float("nan"))
    return {"kappa": float(info.get("kappa", float("nan"))),
            "opposite_share": float(np.mean(np.asarray(samples) @ np.asarray(truth) < 0))}


def group_table(records: Iterable[Mapping], methods: list[str], key: str) -> list[dict]:
    """Per value of `key` (category, joint_type) and method: n and the median of each statistic
    over the samples, with the method's mean direction error (centroid grasp) beside them."""
    rows = []
    records = [r for r in records if r.get("flow")]
    for group in sorted({r[key] for r in records}):
        inside = [r for r in records if r[key] == group]
        for name in methods:
            stats = [r["flow"][name] for r in inside if name in r["flow"]]
            errors = [r["errors"][("centroid", name)] for r in inside
                      if ("centroid", name) in r["errors"]]
            if not stats:
                continue
            row = {key: group, "method": name, "n": len(stats),
                   "error_deg": float(np.mean(errors)) if errors else float("nan")}
            for s in STATS:
                values = np.array([x[s] for x in stats], np.float64)
                row[s] = float(np.nanmedian(values)) if np.isfinite(values).any() else float("nan")
            rows.append(row)
    return rows


def per_sample_rows(records: Iterable[Mapping], methods: list[str]) -> list[dict]:
    """One row per diagnosed (sample, method): sample_id, category, joint_type, view angle,
    joint state (open_fraction; nan where the record has none), method, the centroid direction
    error (nan when it failed) and the statistics."""
    rows = []
    for r in records:
        for name in methods:
            if name in r.get("flow", {}):
                rows.append({"sample_id": r["sample_id"], "category": r["category"],
                             "joint_type": r["joint_type"], "view_angle_deg": r["view_angle_deg"],
                             "open_fraction": r.get("open_fraction", float("nan")),
                             "method": name,
                             "error_deg": r["errors"].get(("centroid", name), float("nan")),
                             **r["flow"][name]})
    return rows


def flow_per_sample_csv(rows: Iterable[Mapping]) -> str:
    """Rows of `per_sample_rows` as CSV (floats to 4 decimals)."""
    columns = ["sample_id", "category", "joint_type", "view_angle_deg", "open_fraction",
               "method", "error_deg",
               *STATS, *ESTIMATE_STATS]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(columns)
    for row in rows:
        values = [row.get(c, float("nan")) for c in columns]
        writer.writerow([f"{v:.4f}" if isinstance(v, float) else v for v in values])
    return buf.getvalue()


def large_error_summary(records: Iterable[Mapping], methods: list[str]) -> dict[str, dict]:
    """Per method: {"large": estimates more than LARGE_ERROR_DEG off, "in_flow": how many of
    those had the net's mean flow more than FLOW_WRONG_DEG off the true one, "bimodal": how
    many had their direction samples split both ways (opposite_share in BIMODAL_SHARE)}."""
    out = {}
    lo, hi = BIMODAL_SHARE
    for name in methods:
        diagnosed = [r for r in records if name in r.get("flow", {})]
        large = [r["flow"][name] for r in diagnosed
                 if r["errors"].get(("centroid", name), 0.0) > LARGE_ERROR_DEG]
        if diagnosed:
            out[name] = {"large": len(large),
                         "in_flow": sum(s["mean_angle_deg"] > FLOW_WRONG_DEG for s in large),
                         "bimodal": sum(lo <= s.get("opposite_share", float("nan")) <= hi
                                        for s in large)}
    return out


def flip_table(records: Iterable[Mapping], methods: list[str]) -> list[dict]:
    """Where the flips (estimates more than FLIP_DEG off, centroid grasp) are: per method and
    (view-angle bin, open-fraction bin) cell holding any of them, the cell's samples and flips,
    and the medians over those flips of the net's magnitude ratio, normal agreement and
    opposite share beside the same medians over the cell's other samples."""
    records = [r for r in records if r.get("flow")]
    rows = []
    for name in methods:
        scored = [r for r in records if ("centroid", name) in r["errors"] and name in r["flow"]]
        for v_lo, v_hi in zip(FLIP_VIEW_BINS[:-1], FLIP_VIEW_BINS[1:], strict=True):
            for o_lo, o_hi in zip(FLIP_OPEN_BINS[:-1], FLIP_OPEN_BINS[1:], strict=True):
                cell = [r for r in scored if v_lo <= r.get("view_angle_deg", float("nan")) < v_hi
                        and o_lo <= r.get("open_fraction", float("nan")) < o_hi]
                flips = [r for r in cell if r["errors"][("centroid", name)] > FLIP_DEG]
                if not flips:
                    continue
                others = [r for r in cell if r not in flips]
                row = {"method": name, "view_deg": (v_lo, v_hi), "open": (o_lo, min(o_hi, 1.0)),
                       "n": len(cell), "flips": len(flips)}
                for stat in ("magnitude_ratio", "normal_agreement", "opposite_share"):
                    for label, group in (("flips", flips), ("others", others)):
                        values = np.array([r["flow"][name].get(stat, float("nan"))
                                           for r in group], np.float64)
                        row[f"{stat}_{label}"] = (float(np.nanmedian(values))
                                                  if np.isfinite(values).any() else float("nan"))
                rows.append(row)
    return rows


def flip_markdown(records: Iterable[Mapping], methods: list[str]) -> list[str]:
    """`flip_table` as markdown lines (none where no method flips)."""
    rows = flip_table(records, methods)
    if not rows:
        return []
    lines = [f"Where the flips are (estimates more than {FLIP_DEG:.0f} deg off, centroid grasp): "
             "each cell of view angle and joint state holding one, with medians over its flips "
             "(and over its other samples):", "",
             r"| method | view angle (deg) | open fraction | n | flips | \|pred\|/\|true\| | "
             "normal vs flow | opposite share |", "|---|---|---|---:|---:|---|---|---|"]
    for r in rows:
        cells = " | ".join(f"{r[f'{s}_flips']:.2f} ({r[f'{s}_others']:.2f})"
                           for s in ("magnitude_ratio", "normal_agreement", "opposite_share"))
        lines.append(f"| {r['method']} | {r['view_deg'][0]:.0f}-{r['view_deg'][1]:.0f} | "
                     f"{r['open'][0]:.2f}-{r['open'][1]:.2f} | {r['n']} | {r['flips']} | "
                     f"{cells} |")
    return [*lines, ""]


def diagnosis_markdown(records: list[Mapping], methods: list[str]) -> str:
    """The diagnosis tables (main-table samples): by category and by joint type."""
    titles = {"angle_deg": "flow angle", "mean_angle_deg": "mean-flow angle",
              "magnitude_ratio": "|pred|/|true|", "profile_corr": "profile corr.",
              "nonrigid": "non-rigidity", "lever_m": "lever (m)",
              "camera_tilt_deg": "tilt to camera", "normal_agreement": "normal vs flow",
              "axis_angle_deg": "axis angle", "axis_side": "axis side"}
    lines = ["Learned flow against the true flow on the same points (main table; medians over "
             "samples; angles in deg; the method's mean direction error beside them):", ""]
    for key in ("category", "joint_type"):
        rows = group_table(records, methods, key)
        if not rows:
            continue
        lines += [f"| {key} | method | n | direction error | "
                  + " | ".join(titles[s] for s in STATS) + " |",
                  "|---|---|---:|---:|" + "---:|" * len(STATS)]
        for r in rows:
            lines.append(f"| {r[key]} | {r['method']} | {r['n']} | {r['error_deg']:.2f} | "
                         + " | ".join(f"{r[s]:.2f}" for s in STATS) + " |")
        lines.append("")
    for name, counts in large_error_summary(records, methods).items():
        lines.append(f"- {name}: {counts['large']} estimates more than {LARGE_ERROR_DEG:.0f} deg "
                     f"off; on {counts['in_flow']} of them the net's mean flow was already more "
                     f"than {FLOW_WRONG_DEG:.0f} deg off the true one (the error is in the flow); "
                     f"on {counts['bimodal']} its direction samples pointed both ways "
                     f"({BIMODAL_SHARE[0]:.0%}-{BIMODAL_SHARE[1]:.0%} against the truth).")
    flips = flip_markdown(records, methods)
    return "\n".join([*lines, *([""] + flips if flips else [])]) + "\n"
