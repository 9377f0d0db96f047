#!/usr/bin/env bash
# One-step set-up on a fresh Debian/Ubuntu machine: system packages (for the tests' real RTSP server, MQTT
# broker, headless browser, video codecs) and a virtual environment .venv with occpos and its dev extra.
#   OCCPOS_SKIP_APT=1   skip the Debian packages (no root, or already installed)
#   OCCPOS_VENV=DIR     virtual environment folder (default .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${OCCPOS_VENV:-.venv}"
PY="${PYTHON:-python3}"

APT_PACKAGES=(
  mosquitto mosquitto-clients                       # MQTT broker for edge node / aggregator tests
  chromium                                          # headless browser for the landmark picker test
  ffmpeg                                            # test video encoding
  gstreamer1.0-tools gstreamer1.0-plugins-base gstreamer1.0-plugins-good gstreamer1.0-plugins-bad
  gstreamer1.0-plugins-ugly gstreamer1.0-libav gstreamer1.0-rtsp gir1.2-gst-rtsp-server-1.0 python3-gi
)
if [ "${OCCPOS_SKIP_APT:-0}" != "1" ]; then
  missing=()
  for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    SUDO=""; [ "$(id -u)" = "0" ] || SUDO="sudo"
    echo "setup: installing Debian packages: ${missing[*]}" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
fi

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null
"$VENV/bin/python" -m pip install -q -e ".[dev]"
echo "setup: ready ($("$VENV/bin/occpos" --version))" >&2
