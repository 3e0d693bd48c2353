"""Reading and writing capture images: colour PNG/JPG (RGB uint8) and 16-bit depth PNG.

Every failure raises `CaptureError` naming the file (camera files: its subclass
`CameraFileError`).
"""

from __future__ import annotations

import logging
import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vitacman.capture.orbbec import CameraParams, CaptureError, read_camera_file

log = logging.getLogger(__name__)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
READ_FORMATS = "PNG or JPG (8-bit colour), 16-bit PNG (depth)"


def strip_private_png_chunks(data: bytes) -> tuple[bytes, list[str]]:
    """The PNG `data` without its private ancillary chunks, and the names removed.

    The Orbbec SDK writes a chunk named `obbc` into its PNGs. Its third letter is lowercase,
    which sets the bit the PNG specification reserves, and libpng (OpenCV's decoder) refuses
    the whole file for it. An ancillary chunk (first letter lowercase) never carries pixels, so
    dropping the private ones (second letter lowercase) or reserved-bit ones leaves the image
    exactly as written. Data that is not a well-formed PNG comes back unchanged.
    """
    if not data.startswith(PNG_SIGNATURE):
        return data, []
    out, removed, at = [PNG_SIGNATURE], [], len(PNG_SIGNATURE)
    while at + 8 <= len(data):
        (length,) = struct.unpack(">I", data[at:at + 4])
        kind = data[at + 4:at + 8]
        end = at + 12 + length
        if end > len(data):
            return data, []
        ancillary, private, reserved = (bool(kind[i] & 0x20) for i in (0, 1, 2))
        if ancillary and (private or reserved):
            removed.append(kind.decode("latin-1"))
        else:
            out.append(data[at:end])
        at = end
    return b"".join(out), removed


def _imread(path: Path, flags: int) -> np.ndarray:
    if not path.is_file():
        raise CaptureError(f"{path}: file not found")
    data = np.fromfile(str(path), dtype=np.uint8)
    image = cv2.imdecode(data, flags) if data.size else None
    if image is None and data.size:
        cleaned, removed = strip_private_png_chunks(data.tobytes())
        if removed:
            image = cv2.imdecode(np.frombuffer(cleaned, np.uint8), flags)
            if image is not None:
                log.info("%s: read without its private PNG chunk(s) %s (written by the sensor's "
                         "SDK; they hold no pixels)", path, ", ".join(removed))
    if image is None:
        raise CaptureError(f"{path}: not a readable image (formats read: {READ_FORMATS})")
    return image


def read_color(path: str | Path) -> np.ndarray:
    """Colour image (PNG/JPG, 8-bit) -> (H, W, 3) uint8 RGB."""
    path = Path(path)
    image = _imread(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint8:
        raise CaptureError(f"{path}: colour image must be 8-bit, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    if image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    raise CaptureError(f"{path}: colour image has {image.shape[2]} channels")


def read_depth(path: str | Path, depth_scale: float = 0.001) -> np.ndarray:
    """16-bit single-channel depth PNG (units of `depth_scale` m, 0 = none) -> (H, W) float32 m."""
    path = Path(path)
    image = _imread(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint16:
        raise CaptureError(f"{path}: depth image must be 16-bit (millimetres), got {image.dtype}"
                           + (f" with {image.shape[2]} channels" if image.ndim == 3 else ""))
    if image.ndim != 2:
        raise CaptureError(f"{path}: depth image must have one channel, got {image.shape[2]}")
    if not image.any():
        raise CaptureError(f"{path}: depth image is all zero (no valid depth)")
    return image.astype(np.float32) * np.float32(depth_scale)


def write_color(path: str | Path, rgb: np.ndarray) -> Path:
    path = Path(path)
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"write_color: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise CaptureError(f"{path}: could not write image")
    return path


def write_depth(path: str | Path, depth_m: np.ndarray, depth_scale: float = 0.001) -> Path:
    """(H, W) depth in metres (0 or non-finite = none) -> 16-bit PNG in units of depth_scale."""
    path = Path(path)
    depth = np.asarray(depth_m, dtype=np.float64)
    units = np.where(np.isfinite(depth) & (depth > 0), np.round(depth / depth_scale), 0)
    if units.max() > np.iinfo(np.uint16).max:
        raise ValueError(f"write_depth: {path}: depth {depth.max():.3f} m exceeds the 16-bit range")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), units.astype(np.uint16)):
        raise CaptureError(f"{path}: could not write image")
    return path


# --- a whole capture ---------------------------------------------------------------------------
@dataclass
class RawCapture:
    """As read: colour (H_c, W_c, 3) uint8 RGB, depth (H_d, W_d) float32 metres, the camera."""

    rgb: np.ndarray
    depth: np.ndarray
    camera: CameraParams
    paths: dict[str, Path]


def read_capture(color_path: str | Path, depth_path: str | Path,
                 camera_path: str | Path) -> RawCapture:
    """Read colour, 16-bit depth and camera file; image sizes must match the camera file."""
    camera = read_camera_file(camera_path)
    rgb = read_color(color_path)
    depth = read_depth(depth_path, camera.depth_scale)
    for path, image, intr, what in ((color_path, rgb, camera.color, "Color"),
                                    (depth_path, depth, camera.depth, "Depth")):
        if image.shape[:2] != (intr.height, intr.width):
            raise CaptureError(f"{path}: image is {image.shape[1]}x{image.shape[0]} but "
                               f"{camera_path} gives {what} {intr.width}x{intr.height}")
    return RawCapture(rgb, depth, camera,
                      {"color": Path(color_path), "depth": Path(depth_path),
                       "camera": Path(camera_path)})
