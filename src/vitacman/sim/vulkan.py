"""Find SAPIEN a Vulkan device: the project's software driver (lavapipe) when there is no GPU.

`scripts/setup_vulkan.sh` (run by `make setup`) unpacks Mesa's lavapipe into
third_party/mesa/ when SAPIEN finds no device. This module points the Vulkan loader at it before
SAPIEN starts, so the entry points work without sourcing anything.
"""

from __future__ import annotations

import ctypes
import os

from vitacman.config import ROOT_DIR

MESA_DIR = ROOT_DIR / "third_party" / "mesa"
MESA_LIBDIR = MESA_DIR / "root" / "usr" / "lib" / "x86_64-linux-gnu"

HELP = (
    "SAPIEN found no Vulkan rendering device. On a machine without a GPU run `make setup` "
    "(or scripts/setup_vulkan.sh), which installs Mesa's software Vulkan driver into "
    "third_party/mesa/; with a GPU, install its Vulkan driver (e.g. the NVIDIA driver's ICD)."
)


class RenderingUnavailable(RuntimeError):
    """No Vulkan device: rendering is impossible on this machine as set up."""


def use_project_vulkan_driver() -> bool:
    """Point Vulkan at third_party/mesa's lavapipe when present and nothing else is configured.

    Preloads its newer libdrm so that the driver resolves it even though LD_LIBRARY_PATH was
    fixed when the process started. Returns True when the project's driver is in use.
    """
    icd = MESA_DIR / "lvp_icd.json"
    if not icd.exists():
        return False
    if os.environ.get("VK_ICD_FILENAMES", str(icd)) != str(icd):
        return False  # the user chose a driver
    os.environ["VK_ICD_FILENAMES"] = str(icd)
    for lib in ("libdrm.so.2", "libdrm_amdgpu.so.1"):
        path = MESA_LIBDIR / lib
        if path.exists():
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return True


def check_rendering() -> None:
    """Raise RenderingUnavailable with what to do when SAPIEN cannot create a renderer."""
    import sapien

    try:
        sapien.render.RenderSystem()
    except RuntimeError as err:
        raise RenderingUnavailable(f"{HELP} (SAPIEN said: {err})") from err


__all__ = ["HELP", "MESA_DIR", "RenderingUnavailable", "check_rendering",
           "use_project_vulkan_driver"]
