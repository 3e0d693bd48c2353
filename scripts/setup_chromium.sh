#!/usr/bin/env bash
# Headless Chromium for the browser test of the demo's report.html (tests/demo/
# test_report_browser.py, through Playwright): Debian's `chromium` package.
#
#   scripts/setup_chromium.sh
#
# Does nothing when a Chromium is found (`chromium` on PATH, or VITACMAN_CHROMIUM). As root on
# Debian it installs the package from the machine's own apt sources; otherwise it says how and
# exits 0: the browser test then skips, naming this script.
set -euo pipefail

if [ -n "${VITACMAN_CHROMIUM:-}" ] && [ -x "${VITACMAN_CHROMIUM}" ]; then
    echo "setup_chromium: ${VITACMAN_CHROMIUM}"
    exit 0
fi
if command -v chromium >/dev/null 2>&1; then
    echo "setup_chromium: $(command -v chromium)"
    exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "setup_chromium: no Chromium; the browser test of report.html will skip. Install" \
         "Debian's package (sudo apt-get install chromium) or set VITACMAN_CHROMIUM" >&2
    exit 0
fi
echo "setup_chromium: installing Debian's chromium"
export DEBIAN_FRONTEND=noninteractive
apt-get -qq update
apt-get -qq install -y --no-install-recommends chromium >/dev/null
echo "setup_chromium: $(command -v chromium)"
