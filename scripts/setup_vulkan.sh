#!/usr/bin/env bash
# Give SAPIEN a Vulkan device on a machine without a GPU: lavapipe, the software Vulkan driver
# of Mesa 25 from Debian bookworm-backports, unpacked into third_party/mesa/ (no root, the
# system's Mesa untouched). Debian 12's own Mesa (22.3) is too old for SAPIEN 3.
#
#   scripts/setup_vulkan.sh [python]    # python: the venv interpreter used for the probe
#
# Does nothing when SAPIEN already finds a rendering device (a GPU, or an earlier run of this
# script). Writes third_party/mesa/env.sh, which the Makefile and `vitacman.sim` pick up.
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="${1:-$ROOT/.venv/bin/python}"
DEST="$ROOT/third_party/mesa"
LIBDIR="$DEST/root/usr/lib/x86_64-linux-gnu"
ICD="$DEST/lvp_icd.json"

probe() {
    "$PY" - <<'PY' >/dev/null 2>&1
import sapien
sapien.render.RenderSystem()
PY
}

if [ -f "$DEST/env.sh" ]; then
    # shellcheck disable=SC1091
    source "$DEST/env.sh"
fi
if probe; then
    echo "setup_vulkan: SAPIEN finds a rendering device"
    exit 0
fi
if [ "$(uname -m)" != "x86_64" ] || ! command -v apt-get >/dev/null || ! command -v dpkg-deb >/dev/null; then
    echo "setup_vulkan: no Vulkan device, and this is not an x86_64 Debian machine: install a" \
         "Vulkan driver (a GPU driver, or Mesa >= 24's lavapipe) to render" >&2
    exit 1
fi

# The machine's own Debian mirror, from its apt sources (deb822 or one-line format).
MIRROR="$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/*.sources 2>/dev/null || true)"
if [ -z "$MIRROR" ]; then
    MIRROR="$(awk '$1 == "deb" && $0 !~ /security/ {print $2; exit}' /etc/apt/sources.list \
        /etc/apt/sources.list.d/*.list 2>/dev/null || true)"
fi
if [ -z "$MIRROR" ]; then
    echo "setup_vulkan: no Debian mirror found in /etc/apt/sources.list*" >&2
    exit 1
fi

echo "setup_vulkan: no Vulkan device; fetching Mesa's lavapipe from bookworm-backports"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$WORK/state/lists/partial" "$WORK/cache/archives/partial" "$WORK/debs"
printf 'deb %s bookworm main\ndeb %s bookworm-backports main\n' "$MIRROR" "$MIRROR" \
    > "$WORK/sources.list"
APT=(-o Dir::State="$WORK/state" -o Dir::Cache="$WORK/cache"
     -o Dir::Etc::SourceList="$WORK/sources.list" -o Dir::Etc::SourceParts=/dev/null
     -o Debug::NoLocking=1 -o APT::Sandbox::User="$(id -un)")
apt-get "${APT[@]}" -qq update
PACKAGES=(mesa-vulkan-drivers/bookworm-backports libdrm2/bookworm-backports
          libdrm-amdgpu1/bookworm-backports)
# Runtime dependencies this machine lacks (libvulkan1 is not needed: SAPIEN ships a loader).
for dep in $(apt-cache "${APT[@]}" depends mesa-vulkan-drivers/bookworm-backports 2>/dev/null \
        | awk '/Depends: [a-z]/ {print $2}'); do
    case "$dep" in libdrm2|libdrm-amdgpu1|libvulkan1) continue ;; esac
    if ! dpkg-query -W -f='${Status}' "$dep" 2>/dev/null | grep -q "ok installed"; then
        PACKAGES+=("$dep")
    fi
done
(cd "$WORK/debs" && apt-get "${APT[@]}" -qq download "${PACKAGES[@]}")

STAGE="$DEST.partial"
rm -rf "$STAGE"
mkdir -p "$STAGE/root"
for deb in "$WORK"/debs/*.deb; do
    dpkg-deb -x "$deb" "$STAGE/root"
done
rm -rf "$DEST"
mv "$STAGE" "$DEST"
cat > "$ICD" <<JSON
{
    "file_format_version": "1.0.0",
    "ICD": {"library_path": "$LIBDIR/libvulkan_lvp.so", "api_version": "1.3.0"}
}
JSON
cat > "$DEST/env.sh" <<SH
# Written by scripts/setup_vulkan.sh: the software Vulkan driver for SAPIEN.
export VK_ICD_FILENAMES="$ICD"
export LD_LIBRARY_PATH="$LIBDIR\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
SH
# shellcheck disable=SC1091
source "$DEST/env.sh"
if probe; then
    echo "setup_vulkan: lavapipe ready ($(ls "$WORK"/debs | tr '\n' ' '))"
else
    echo "setup_vulkan: lavapipe unpacked in $DEST but SAPIEN still finds no device" >&2
    exit 1
fi
