#!/usr/bin/env bash
# Install Debian's chromium for the browser test (tests/test_browser.py) when
# it is missing. Needs root (apt-get); otherwise it only reports what it found.
# Prints the path of the chromium binary on success ($RPOSE_CHROMIUM, if set,
# names a binary to use instead; support.browser.find_chromium honours it too).
set -euo pipefail

find_chromium() {
    for c in "${RPOSE_CHROMIUM:-}" /usr/bin/chromium /usr/bin/chromium-browser; do
        if [ -n "$c" ] && [ -x "$c" ]; then
            echo "$c"
            return 0
        fi
    done
    command -v chromium 2>/dev/null || command -v chromium-browser 2>/dev/null || return 1
}

if path=$(find_chromium); then
    echo "chromium already installed: $path"
    exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
    echo "chromium is missing and this script is not run as root; install it with" >&2
    echo "  sudo apt-get update && sudo apt-get install -y chromium" >&2
    exit 1
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "chromium is missing and apt-get is not available (not Debian/Ubuntu?)" >&2
    exit 1
fi

export DEBIAN_FRONTEND=noninteractive
apt-get update
apt-get install -y chromium

if path=$(find_chromium); then
    echo "chromium installed: $path"
    "$path" --version || true
    exit 0
fi
echo "apt-get finished but no chromium binary was found" >&2
exit 1
