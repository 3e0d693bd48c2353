"""RGB-D captures: camera files (Orbbec .ini, JSON), images, undistortion, registration of
depth into the colour frame, depth-edge filtering, depth refinement, synthetic captures.

No simulator import here: `vitacman.capture.synthetic` (SAPIEN) is imported on its own.
"""

from vitacman.capture.images import (
    CaptureError,
    RawCapture,
    read_capture,
    read_color,
    read_depth,
    write_color,
    write_depth,
)
from vitacman.capture.orbbec import (
    CameraFileError,
    CameraParams,
    read_camera_file,
    read_json_camera,
    read_orbbec_ini,
    write_json_camera,
    write_orbbec_ini,
)
from vitacman.capture.refine import (
    DepthAnythingV2Refiner,
    DepthRefiner,
    NoRefiner,
    RefinedDepth,
    RelativeDepthRefiner,
    make_refiner,
    ransac_disparity_fit,
    refine_depth,
)
from vitacman.capture.registration import (
    RGBDFrame,
    distort_maps,
    filter_depth_edges,
    frame_from_config,
    process_capture,
    register_depth,
    undistort_color,
    undistort_depth,
    undistort_maps,
)

__all__ = [
    "CameraFileError", "CameraParams", "CaptureError", "DepthAnythingV2Refiner", "DepthRefiner",
    "NoRefiner", "RGBDFrame", "RawCapture", "RefinedDepth", "RelativeDepthRefiner",
    "distort_maps", "filter_depth_edges", "frame_from_config", "make_refiner", "process_capture",
    "ransac_disparity_fit",
    "read_camera_file", "read_capture", "read_color", "read_depth", "read_json_camera",
    "read_orbbec_ini", "refine_depth", "register_depth", "undistort_color", "undistort_depth",
    "undistort_maps", "write_color", "write_depth", "write_json_camera", "write_orbbec_ini",
]
