"""Camera files: the Orbbec .ini round-trips, missing keys name the file and key; JSON too."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vitacman.capture import (
    CameraFileError,
    CameraParams,
    read_camera_file,
    read_orbbec_ini,
    write_json_camera,
    write_orbbec_ini,
)
from vitacman.geometry import Intrinsics


def femto_like() -> CameraParams:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.6, 0.1], degrees=True).as_matrix()
    T[:3, 3] = [-0.032112, -0.001985, 0.0039917]
    return CameraParams(
        color=Intrinsics(746.2831, 746.0117, 639.8762, 366.4125, 1280, 720),
        depth=Intrinsics(504.1173, 504.2219, 321.0436, 325.6741, 640, 576),
        color_distortion=[0.0761, -0.1044, 0.000157, -1.39e-5, 0.0432, 0.0, 0.0, 0.0],
        depth_distortion=[5.4, 3.1, 3.2e-5, -6.1e-5, 0.16, 5.7, 4.9, 0.8],
        T_color_depth=T)


# SDK-style text: sections in the export order, k1..k6 then p1, p2, translation in mm.
SDK_TEXT = """[ColorIntrinsic]
fx=746.5
fy=746.25
cx=639.5
cy=366.0
width=1280
height=720

[ColorDistortion]
k1=0.07
k2=-0.1
k3=0.04
k4=0
k5=0
k6=0
p1=0.0002
p2=-0.00001

[DepthIntrinsic]
fx=504
fy=504.5
cx=321
cy=325.5
width=640
height=576

[DepthDistortion]
k1=5.4
k2=3.1
k3=0.16
k4=5.7
k5=4.9
k6=0.8
p1=0.00003
p2=-0.00006

[D2CTransformParam]
rot0=1
rot1=0
rot2=0
rot3=0
rot4=1
rot5=0
rot6=0
rot7=0
rot8=1
trans0=-32.1
trans1=-2
trans2=4
"""


def test_ini_round_trip(tmp_path):
    params = femto_like()
    path = write_orbbec_ini(tmp_path / "camera.ini", params)
    back = read_orbbec_ini(path)
    assert back.color == params.color and back.depth == params.depth
    np.testing.assert_array_equal(back.color_distortion, params.color_distortion)
    np.testing.assert_array_equal(back.depth_distortion, params.depth_distortion)
    np.testing.assert_allclose(back.T_color_depth, params.T_color_depth, rtol=0, atol=1e-15)
    assert back.depth_scale == 0.001
    again = write_orbbec_ini(tmp_path / "again.ini", back)
    assert again.read_text() == path.read_text()


def test_sdk_layout_is_read_with_opencv_order_and_metres(tmp_path):
    path = tmp_path / "CameraParam.ini"
    path.write_text(SDK_TEXT)
    p = read_camera_file(path)
    assert p.color == Intrinsics(746.5, 746.25, 639.5, 366.0, 1280, 720)
    assert p.depth.width == 640 and p.depth.height == 576
    # OpenCV order: k1, k2, p1, p2, k3, k4, k5, k6
    np.testing.assert_array_equal(p.depth_distortion, [5.4, 3.1, 3e-5, -6e-5, 0.16, 5.7, 4.9, 0.8])
    np.testing.assert_allclose(p.T_color_depth[:3, 3], [-0.0321, -0.002, 0.004])
    np.testing.assert_array_equal(p.T_color_depth[:3, :3], np.eye(3))


@pytest.mark.parametrize("section,key", [("DepthIntrinsic", "cx"), ("D2CTransformParam", "trans2"),
                                         ("ColorIntrinsic", "height")])
def test_missing_key_names_file_and_key(tmp_path, section, key):
    lines = SDK_TEXT.splitlines()
    start = lines.index(f"[{section}]")
    drop = next(i for i in range(start, len(lines)) if lines[i].startswith(f"{key}="))
    path = tmp_path / "broken.ini"
    path.write_text("\n".join(lines[:drop] + lines[drop + 1:]))
    with pytest.raises(CameraFileError, match=rf"broken\.ini.*'{key}'.*\[{section}\]"):
        read_orbbec_ini(path)


def test_missing_distortion_terms_are_zero_and_logged(tmp_path, caplog):
    """Femto Bolt files without k4-k6: taken as 0, as the SDK's parser does, and said so."""
    lines = [line for line in SDK_TEXT.splitlines()
             if not (line.startswith(("k4=", "k5=", "k6=")))]
    path = tmp_path / "no_k456.ini"
    path.write_text("\n".join(lines))
    with caplog.at_level("INFO", logger="vitacman.capture.orbbec"):
        p = read_orbbec_ini(path)
    np.testing.assert_array_equal(p.depth_distortion, [5.4, 3.1, 3e-5, -6e-5, 0.16, 0, 0, 0])
    assert p.color_distortion[5:].tolist() == [0.0, 0.0, 0.0]
    said = [r.getMessage() for r in caplog.records]
    assert any("[DepthDistortion] has no k4, k5, k6: taken as 0" in m for m in said), said
    assert any("[ColorDistortion] has no k4, k5, k6" in m for m in said), said


def test_missing_section_and_file_and_bad_number(tmp_path):
    path = tmp_path / "nosection.ini"
    path.write_text(SDK_TEXT.replace("[DepthIntrinsic]", "[Something]"))
    with pytest.raises(CameraFileError, match=r"nosection\.ini.*\[DepthIntrinsic\]"):
        read_orbbec_ini(path)
    with pytest.raises(CameraFileError, match=r"absent\.ini.*not found"):
        read_orbbec_ini(tmp_path / "absent.ini")
    bad = tmp_path / "bad.ini"
    bad.write_text(SDK_TEXT.replace("fx=504\n", "fx=abc\n"))
    with pytest.raises(CameraFileError, match=r"bad\.ini.*fx"):
        read_orbbec_ini(bad)


def test_json_round_trip_and_colour_only(tmp_path):
    params = femto_like()
    back = read_camera_file(write_json_camera(tmp_path / "cam.json", params))
    assert back.color == params.color and back.depth == params.depth
    np.testing.assert_allclose(back.T_color_depth, params.T_color_depth)
    np.testing.assert_array_equal(back.depth_distortion, params.depth_distortion)
    only = tmp_path / "colour_only.json"
    only.write_text('{"color": {"fx": 600, "fy": 600, "cx": 319.5, "cy": 239.5, '
                    '"width": 640, "height": 480, "distortion": [0.1, -0.05, 0, 0]}}')
    p = read_camera_file(only)
    assert p.depth == p.color
    np.testing.assert_array_equal(p.T_color_depth, np.eye(4))
    np.testing.assert_array_equal(p.color_distortion, [0.1, -0.05, 0, 0, 0, 0, 0, 0])
    missing = tmp_path / "missing.json"
    missing.write_text('{"color": {"fx": 600, "fy": 600, "cx": 319.5, "width": 640, '
                       '"height": 480}}')
    with pytest.raises(CameraFileError, match=r"missing\.json.*'cy'"):
        read_camera_file(missing)
