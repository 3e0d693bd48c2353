"""One SAPIEN-rendered synthetic capture shared by the capture and perception tests (rendering
is the expensive part: done once per test session, imported as `capture.synthetic_scenes`
from both test folders so that both see the same cache).

The scene: a procedural microwave (one revolute door with a bar handle), the door opened 15%
of its range (0.28 rad), seen from the front-left and above at 1.2 bounding-box diagonals
(~0.6 m: it reaches out to where the lens distortion is strong, and the 1 mm depth steps stay
under half a pixel's footprint), written in the Orbbec format with its ground truth.
"""

from __future__ import annotations

import numpy as np

_CACHE: dict = {}


def microwave_capture(tmp_path_factory, sim, spec=None):
    """(SyntheticCapture, paths) written into a session temporary folder; `sim` is the
    `vitacman.sim` module (the `renderer` fixture); `spec`: the cameras (a
    `SyntheticCaptureSpec`, default its defaults), one cached capture per spec."""
    key = ("microwave", None if spec is None else repr(spec))
    if key not in _CACHE:
        from vitacman.assets.catalog import procedural_catalog
        from vitacman.assets.index import read_index
        from vitacman.capture.synthetic import render_synthetic_capture, write_synthetic_capture

        result = procedural_catalog(tmp_path_factory.mktemp("assets"), ["microwave"])
        model = read_index(result.index_json)[0].model
        (part,) = model.movable_parts
        qpos = np.array([part.lower + 0.15 * (part.upper - part.lower)])
        bounds = sim.ArticulatedScene(model, sim.RenderSettings(width=16, height=16)).bounds()
        centre, diag = bounds.mean(0), np.linalg.norm(bounds[1] - bounds[0])
        T_world_color = sim.look_at(centre + diag * np.array([-1.15, -0.32, 0.32]), centre)
        capture = render_synthetic_capture(model, qpos, T_world_color, spec)
        paths = write_synthetic_capture(capture, tmp_path_factory.mktemp("capture"))
        _CACHE[key] = capture, paths
    return _CACHE[key]
