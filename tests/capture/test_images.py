"""Bad inputs: each a clear error naming the file."""

import cv2
import numpy as np
import pytest

from vitacman.capture import (
    CameraParams,
    CaptureError,
    read_capture,
    read_color,
    read_depth,
    write_color,
    write_depth,
    write_orbbec_ini,
)
from vitacman.geometry import Intrinsics


@pytest.fixture
def capture_files(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(36, 48, 3), dtype=np.uint8)
    depth = rng.uniform(0.4, 2.0, size=(24, 32)).astype(np.float32)
    cam = CameraParams(Intrinsics(40.0, 40.0, 23.5, 17.5, 48, 36),
                       Intrinsics(30.0, 30.0, 15.5, 11.5, 32, 24))
    return (write_color(tmp_path / "color.png", rgb), write_depth(tmp_path / "depth.png", depth),
            write_orbbec_ini(tmp_path / "camera.ini", cam), rgb, depth)


def test_round_trip_colour_rgb_order_and_depth_mm(capture_files):
    color, depth, camera, rgb, d = capture_files
    raw = read_capture(color, depth, camera)
    np.testing.assert_array_equal(raw.rgb, rgb)  # RGB, not OpenCV's BGR
    assert raw.depth.dtype == np.float32
    np.testing.assert_allclose(raw.depth, d, atol=0.0005 + 1e-6)  # 1 mm steps
    assert cv2.imread(str(depth), cv2.IMREAD_UNCHANGED).dtype == np.uint16


def test_jpg_colour(tmp_path):
    path = tmp_path / "c.jpg"
    cv2.imwrite(str(path), np.full((8, 8, 3), (10, 20, 200), np.uint8))  # BGR on disk
    assert tuple(int(c) for c in read_color(path)[4, 4]) == pytest.approx((200, 20, 10), abs=3)


def test_missing_and_unreadable_files(capture_files, tmp_path):
    color, depth, camera, *_ = capture_files
    with pytest.raises(CaptureError, match=r"nothere\.png: file not found"):
        read_capture(tmp_path / "nothere.png", depth, camera)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png at all")
    with pytest.raises(CaptureError, match=r"junk\.png: not a readable image"):
        read_depth(junk)
    with pytest.raises(CaptureError, match=r"camera_missing\.ini"):
        read_capture(color, depth, tmp_path / "camera_missing.ini")


def insert_chunk(png: bytes, kind: bytes, data: bytes) -> bytes:
    """`png` with a chunk of type `kind` right after IHDR (CRC included)."""
    import struct
    import zlib

    chunk = (struct.pack(">I", len(data)) + kind + data
             + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    return png[:33] + chunk + png[33:]  # signature (8) + IHDR (25)


def test_sensor_pngs_with_a_private_obbc_chunk_are_read(capture_files, tmp_path, caplog):
    """The Orbbec SDK's `obbc` chunk (reserved bit set): libpng refuses the file, we read it
    with the same pixels."""
    _, depth_path, _, _, depth = capture_files
    sensor = tmp_path / "Depth_32x24.png"
    sensor.write_bytes(insert_chunk(depth_path.read_bytes(), b"obbc", bytes(range(64))))
    assert cv2.imread(str(sensor), cv2.IMREAD_UNCHANGED) is None  # what OpenCV alone does
    with caplog.at_level("INFO", logger="vitacman.capture.images"):
        got = read_depth(sensor)
    np.testing.assert_array_equal(got, read_depth(depth_path))
    assert any("obbc" in r.getMessage() for r in caplog.records)
    colour, _, _, rgb, _ = capture_files
    shot = tmp_path / "Color.png"
    shot.write_bytes(insert_chunk(colour.read_bytes(), b"obbc", b"\x01\x02"))
    np.testing.assert_array_equal(read_color(shot), rgb)
    broken = tmp_path / "broken.png"  # a critical chunk cut short is still an error
    broken.write_bytes(depth_path.read_bytes()[:60])
    with pytest.raises(CaptureError, match="broken.png: not a readable image.*16-bit PNG"):
        read_depth(broken)


def test_wrong_depth_dtype(tmp_path):
    path = tmp_path / "depth8.png"
    cv2.imwrite(str(path), np.full((8, 8), 100, np.uint8))
    with pytest.raises(CaptureError, match=r"depth8\.png: depth image must be 16-bit"):
        read_depth(path)
    three = tmp_path / "depth_rgb16.png"
    cv2.imwrite(str(three), np.full((8, 8, 3), 1000, np.uint16))
    with pytest.raises(CaptureError, match=r"depth_rgb16\.png: depth image must have one channel"):
        read_depth(three)


def test_all_zero_depth(tmp_path):
    path = tmp_path / "zero.png"
    cv2.imwrite(str(path), np.zeros((8, 8), np.uint16))
    with pytest.raises(CaptureError, match=r"zero\.png: depth image is all zero"):
        read_depth(path)


def test_mismatched_sizes(capture_files, tmp_path):
    color, depth, camera, *_ = capture_files
    small = write_color(tmp_path / "small.png", np.zeros((30, 48, 3), np.uint8))
    with pytest.raises(CaptureError, match=r"small\.png: image is 48x30 but .*camera\.ini gives "
                                           r"Color 48x36"):
        read_capture(small, depth, camera)
    wrong = write_depth(tmp_path / "wrong_depth.png", np.ones((24, 30)))
    with pytest.raises(CaptureError, match=r"wrong_depth\.png: image is 30x24 .* Depth 32x24"):
        read_capture(color, wrong, camera)


def test_capture_config_group_runs_the_front_half(capture_files):
    from omegaconf import OmegaConf

    from vitacman.capture import frame_from_config
    from vitacman.config import compose

    color, depth, camera, rgb, _ = capture_files
    cfg = compose("infer", [f"capture.color={color}",
                            f"capture.depth={depth}", f"capture.camera={camera}",
                            "capture.edge_threshold=0"])
    frame = frame_from_config(OmegaConf.to_container(cfg.capture, resolve=True))
    assert frame.rgb.shape == rgb.shape and frame.depth.shape == rgb.shape[:2]
    assert frame.refinement.scale is None  # depth_refiner: none
    np.testing.assert_array_equal(frame.depth, frame.sensor_depth)
    assert (frame.depth > 0).mean() > 0.3
