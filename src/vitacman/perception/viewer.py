"""`scene.html`: an interactive 3-D view of an inference result that opens offline.

One self-contained file (plotly.js inlined, no network): the coloured cloud of the colour
camera, each pair's movable and holdable points, the gripper at its grasp and the direction
arrow, all in the colour camera frame (OpenCV: x right, y down, z forward; the view starts
from the camera). Every trace can be hidden from the legend; drag to turn, scroll to zoom.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vitacman.data._atomic import write_bytes_atomic
from vitacman.geometry import unproject_depth
from vitacman.perception.gripper import GripperModel, arrow_mesh, gripper_mesh

PAIR_COLORS = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6")
MAX_CLOUD_POINTS = 60_000
MAX_PART_POINTS = 8_000


def _subsample(mask: np.ndarray, limit: int) -> np.ndarray:
    """Flat indices of at most `limit` True pixels of `mask`, evenly spaced."""
    idx = np.flatnonzero(mask)
    return idx[np.linspace(0, len(idx) - 1, limit).astype(np.int64)] if len(idx) > limit else idx


def _mesh(verts: np.ndarray, faces: np.ndarray, color: str, name: str, group: str) -> dict:
    return {"type": "mesh3d", "x": verts[:, 0], "y": verts[:, 1], "z": verts[:, 2],
            "i": faces[:, 0], "j": faces[:, 1], "k": faces[:, 2], "color": color,
            "opacity": 1.0, "name": name, "legendgroup": group, "showlegend": True,
            "flatshading": True}


def _points(xyz: np.ndarray, **trace) -> dict:
    return {"type": "scatter3d", "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
            "mode": "markers", **trace}


def scene_figure(result, gripper: GripperModel, arrow_length: float = 0.1) -> dict:
    """The plotly figure of an `InferenceResult` (see the module docstring), as the plain
    dict plotly.js reads: plotly's per-element validation of the cloud's 60,000 colours took
    seconds, for a figure whose every key is fixed here."""
    frame = result.frame
    points, valid = unproject_depth(frame.depth.astype(np.float64), frame.intrinsics.K)
    flat_points, flat_rgb = points.reshape(-1, 3), frame.rgb.reshape(-1, 3)
    keep = _subsample(valid, MAX_CLOUD_POINTS)
    colours = [f"rgb({r},{g},{b})" for r, g, b in flat_rgb[keep]]
    traces = [_points(flat_points[keep], name="scene", marker={"size": 1.5, "color": colours},
                      hoverinfo="skip")]
    for i, part in enumerate(result.parts):
        colour, group = PAIR_COLORS[i % len(PAIR_COLORS)], f"pair {i}"
        masks = [("movable", part.pair.movable_mask, 2.0)]
        if part.pair.holdable_mask is not None:
            masks.append(("holdable", part.pair.holdable_mask, 3.0))
        for what, mask, size in masks:
            idx = _subsample(np.asarray(mask, bool) & valid, MAX_PART_POINTS)
            traces.append(_points(
                flat_points[idx], name=f"pair {i} {what}", legendgroup=group,
                marker={"size": size, "color": colour,
                        "opacity": 0.6 if what == "movable" else 0.9}, hoverinfo="name"))
        if part.grasp is not None:
            verts, faces, _ = gripper_mesh(gripper, part.grasp.width, part.grasp.T_cam_gripper)
            traces.append(_mesh(verts, faces, "#808080", f"pair {i} gripper", group))
        if part.direction is not None:
            verts, faces = arrow_mesh(part.direction_point, part.direction, arrow_length)
            traces.append(_mesh(verts, faces, "#ffd700", f"pair {i} direction", group))
    layout = {
        "title": {"text": f"{len(result.parts)} pairs; direction: {result.direction_source}"},
        "margin": {"l": 0, "r": 0, "t": 40, "b": 0}, "legend": {"itemsizing": "constant"},
        "scene": {"aspectmode": "data", "xaxis": {"title": {"text": "x (m)"}},
                  "yaxis": {"title": {"text": "y (m, down)"}},
                  "zaxis": {"title": {"text": "z (m, forward)"}},
                  "camera": {"up": {"x": 0, "y": -1, "z": 0}, "eye": {"x": 0, "y": 0, "z": -1.6},
                             "center": {"x": 0, "y": 0, "z": 0}}}}
    return {"data": traces, "layout": layout}


def write_scene_html(path: str | Path, result, gripper: GripperModel,
                     arrow_length: float = 0.1) -> Path:
    """Write `scene.html` (temporary name, then rename); returns its path."""
    import plotly.io as pio

    html = pio.to_html(scene_figure(result, gripper, arrow_length), validate=False,
                       include_plotlyjs=True, full_html=True)
    return write_bytes_atomic(Path(path), html.encode())
