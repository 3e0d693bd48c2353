"""Camera files: the Orbbec SDK `.ini` export (Femto Bolt) and a plain JSON intrinsics file.

Orbbec `.ini` layout (the key names the Orbbec SDK's own Femto Bolt parser reads)::

    [ColorIntrinsic]      fx, fy, cx, cy (pixels), width, height
    [ColorDistortion]     k1, k2, k3, k4, k5, k6, p1, p2   (Brown-Conrady K6; a missing
                          term is 0, as in the SDK's parser; the log says which)
    [DepthIntrinsic]      fx, fy, cx, cy, width, height
    [DepthDistortion]     k1, k2, k3, k4, k5, k6, p1, p2
    [D2CTransformParam]   rot0 .. rot8 (row-major R), trans0 .. trans2 (millimetres)

D2C maps a depth-camera point to the colour camera: p_color = R p_depth + t, i.e. it is
`T_color_depth`. The K6 model is OpenCV's rational model; coefficients are kept in OpenCV's
order (k1, k2, p1, p2, k3, k4, k5, k6). Pixel centres sit at integer (u, v), as in OpenCV.

JSON layout (other cameras; metres)::

    {"color": {"fx": .., "fy": .., "cx": .., "cy": .., "width": .., "height": ..,
               "distortion": [k1, k2, p1, p2, k3, k4, k5, k6]},       # optional, any prefix
     "depth": {... same keys ...},                                     # optional
     "T_color_depth": [[...4x4, metres...]],                           # optional, identity
     "depth_scale": 0.001}                                             # optional, m per unit

Without a "depth" entry the depth image is taken as already registered to the colour image
(same intrinsics, no distortion of its own beyond the colour one, identity transform).
"""

from __future__ import annotations

import configparser
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vitacman.geometry import Intrinsics

INTRINSIC_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "k5", "k6", "p1", "p2")
ROT_KEYS = tuple(f"rot{i}" for i in range(9))
TRANS_KEYS = tuple(f"trans{i}" for i in range(3))

log = logging.getLogger(__name__)


class CaptureError(ValueError):
    """An input file of a capture that cannot be used; the message names the file."""


class CameraFileError(CaptureError):
    """A camera file that cannot be used; the message names the file (and key)."""


def _opencv_order(d: dict[str, float]) -> np.ndarray:
    """Orbbec k1..k6, p1, p2 -> OpenCV (k1, k2, p1, p2, k3, k4, k5, k6)."""
    return np.array([d["k1"], d["k2"], d["p1"], d["p2"], d["k3"], d["k4"], d["k5"], d["k6"]],
                    dtype=np.float64)


def _as_distortion(coeffs) -> np.ndarray:
    """Any OpenCV-ordered coefficient list (4, 5, 8 or fewer) -> 8 coefficients."""
    c = np.zeros(8, dtype=np.float64)
    values = np.asarray([] if coeffs is None else coeffs, dtype=np.float64).ravel()
    if values.size > 8:
        raise ValueError(f"at most 8 distortion coefficients (k1, k2, p1, p2, k3..k6), "
                         f"got {values.size}")
    c[: values.size] = values
    return c


@dataclass
class CameraParams:
    """Colour and depth camera of one RGB-D sensor.

    `color_distortion` / `depth_distortion`: 8 coefficients in OpenCV's rational order
    (k1, k2, p1, p2, k3, k4, k5, k6). `T_color_depth`: 4x4, depth camera -> colour camera,
    metres. `depth_scale`: metres per unit of the depth image (0.001 for millimetres).
    """

    color: Intrinsics
    depth: Intrinsics
    color_distortion: np.ndarray = field(default_factory=lambda: np.zeros(8))
    depth_distortion: np.ndarray = field(default_factory=lambda: np.zeros(8))
    T_color_depth: np.ndarray = field(default_factory=lambda: np.eye(4))
    depth_scale: float = 0.001

    def __post_init__(self) -> None:
        self.color_distortion = _as_distortion(self.color_distortion)
        self.depth_distortion = _as_distortion(self.depth_distortion)
        self.T_color_depth = np.asarray(self.T_color_depth, dtype=np.float64)
        if self.T_color_depth.shape != (4, 4):
            raise ValueError(f"T_color_depth must be 4x4, got {self.T_color_depth.shape}")


# --- Orbbec .ini -------------------------------------------------------------------------------
def _section(cfg: configparser.ConfigParser, path: Path, name: str, keys,
             default: float | None = None) -> dict[str, float]:
    """The keys of section [name] as floats; a missing key is an error, or `default` (logged)."""
    if not cfg.has_section(name):
        raise CameraFileError(f"{path}: missing section [{name}]")
    out = {}
    missing = [key for key in keys if not cfg.has_option(name, key)]
    if missing and default is None:
        raise CameraFileError(f"{path}: missing key '{missing[0]}' in section [{name}]")
    if missing:
        log.info("%s: [%s] has no %s: taken as %g, as the Orbbec SDK does", path, name,
                 ", ".join(missing), default)
        out.update(dict.fromkeys(missing, float(default)))
    for key in keys:
        if key in out:
            continue
        raw = cfg.get(name, key)
        try:
            out[key] = float(raw)
        except ValueError:
            raise CameraFileError(f"{path}: [{name}] {key} = {raw!r} is not a number") from None
    return out


def _intrinsics(values: dict[str, float], path: Path, name: str) -> Intrinsics:
    try:
        return Intrinsics(values["fx"], values["fy"], values["cx"], values["cy"],
                          int(round(values["width"])), int(round(values["height"])))
    except ValueError as err:
        raise CameraFileError(f"{path}: [{name}]: {err}") from None


def read_orbbec_ini(path: str | Path) -> CameraParams:
    """Read an Orbbec camera-parameter `.ini` (see the module docstring for the layout)."""
    path = Path(path)
    if not path.is_file():
        raise CameraFileError(f"{path}: camera file not found")
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.optionxform = str  # keys are case-sensitive (rot0, k1, ...)
    try:
        cfg.read_string(path.read_text(encoding="utf-8-sig"), source=str(path))
    except (configparser.Error, UnicodeDecodeError) as err:
        raise CameraFileError(f"{path}: not a readable .ini file: {err}") from None
    color = _intrinsics(_section(cfg, path, "ColorIntrinsic", INTRINSIC_KEYS), path,
                        "ColorIntrinsic")
    depth = _intrinsics(_section(cfg, path, "DepthIntrinsic", INTRINSIC_KEYS), path,
                        "DepthIntrinsic")
    color_d = _opencv_order(_section(cfg, path, "ColorDistortion", DISTORTION_KEYS, 0.0))
    depth_d = _opencv_order(_section(cfg, path, "DepthDistortion", DISTORTION_KEYS, 0.0))
    d2c = _section(cfg, path, "D2CTransformParam", ROT_KEYS + TRANS_KEYS)
    T = np.eye(4)
    T[:3, :3] = np.array([d2c[k] for k in ROT_KEYS]).reshape(3, 3)
    T[:3, 3] = np.array([d2c[k] for k in TRANS_KEYS]) / 1000.0  # mm -> m
    return CameraParams(color, depth, color_d, depth_d, T, depth_scale=0.001)


def _fmt(x: float) -> str:
    return repr(float(x))  # shortest string that round-trips exactly


def write_orbbec_ini(path: str | Path, params: CameraParams) -> Path:
    """Write `params` as an Orbbec `.ini` (translation in millimetres); returns the path."""
    path = Path(path)
    lines: list[str] = []
    for name, intr, dist in (("Color", params.color, params.color_distortion),
                             ("Depth", params.depth, params.depth_distortion)):
        lines.append(f"[{name}Intrinsic]")
        lines += [f"fx={_fmt(intr.fx)}", f"fy={_fmt(intr.fy)}", f"cx={_fmt(intr.cx)}",
                  f"cy={_fmt(intr.cy)}", f"width={int(intr.width)}", f"height={int(intr.height)}",
                  ""]
        k1, k2, p1, p2, k3, k4, k5, k6 = (float(c) for c in dist)
        lines.append(f"[{name}Distortion]")
        lines += [f"{k}={_fmt(v)}" for k, v in (("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4),
                                                ("k5", k5), ("k6", k6), ("p1", p1), ("p2", p2))]
        lines.append("")
    lines.append("[D2CTransformParam]")
    R = params.T_color_depth[:3, :3].ravel()
    t = params.T_color_depth[:3, 3] * 1000.0
    lines += [f"rot{i}={_fmt(R[i])}" for i in range(9)]
    lines += [f"trans{i}={_fmt(t[i])}" for i in range(3)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# --- JSON --------------------------------------------------------------------------------------
def _json_camera(entry, path: Path, name: str) -> tuple[Intrinsics, np.ndarray]:
    if not isinstance(entry, dict):
        raise CameraFileError(f"{path}: '{name}' must be an object with {INTRINSIC_KEYS}")
    for key in INTRINSIC_KEYS:
        if key not in entry:
            raise CameraFileError(f"{path}: missing key '{key}' in '{name}'")
    try:
        intr = Intrinsics(float(entry["fx"]), float(entry["fy"]), float(entry["cx"]),
                          float(entry["cy"]), int(entry["width"]), int(entry["height"]))
        dist = _as_distortion(entry.get("distortion"))
    except (TypeError, ValueError) as err:
        raise CameraFileError(f"{path}: '{name}': {err}") from None
    return intr, dist


def read_json_camera(path: str | Path) -> CameraParams:
    """Read the plain JSON intrinsics file (see the module docstring for the layout)."""
    path = Path(path)
    if not path.is_file():
        raise CameraFileError(f"{path}: camera file not found")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CameraFileError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(data, dict) or "color" not in data:
        raise CameraFileError(f"{path}: missing key 'color'")
    color, color_d = _json_camera(data["color"], path, "color")
    if "depth" in data:
        depth, depth_d = _json_camera(data["depth"], path, "depth")
    else:
        depth, depth_d = color, color_d
    try:
        T = np.asarray(data.get("T_color_depth", np.eye(4)), dtype=np.float64)
        scale = float(data.get("depth_scale", 0.001))
        return CameraParams(color, depth, color_d, depth_d, T, scale)
    except (TypeError, ValueError) as err:
        raise CameraFileError(f"{path}: {err}") from None


def write_json_camera(path: str | Path, params: CameraParams) -> Path:
    def entry(intr: Intrinsics, dist: np.ndarray) -> dict:
        return {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                "width": intr.width, "height": intr.height,
                "distortion": [float(c) for c in dist]}

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "color": entry(params.color, params.color_distortion),
        "depth": entry(params.depth, params.depth_distortion),
        "T_color_depth": params.T_color_depth.tolist(),
        "depth_scale": params.depth_scale,
    }, indent=2) + "\n", encoding="utf-8")
    return path


def read_camera_file(path: str | Path) -> CameraParams:
    """`.ini` -> Orbbec export, `.json` -> plain JSON intrinsics."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ini":
        return read_orbbec_ini(path)
    if suffix == ".json":
        return read_json_camera(path)
    raise CameraFileError(f"{path}: unknown camera file type (expected .ini or .json)")
