#!/usr/bin/env bash
# One-step set-up on a fresh Debian/Ubuntu machine: system packages and a virtual environment .venv with occpos.
#   scripts/setup.sh            the full set for the tests (default): Debian packages for the tests' real RTSP
#                               server, MQTT broker, headless browser and video encoding, and occpos with its
#                               dev extra (pytest, ruff, mypy, ...)
#   scripts/setup.sh --demo     only what scripts/demo.sh uses: no Debian packages, occpos without extras
#   scripts/setup.sh --list     print what would be installed (lines 'apt: ...' and 'pip: ...') and exit
#   OCCPOS_SETUP=demo           same as --demo
#   OCCPOS_SKIP_APT=1           skip the Debian packages (no root, or already installed)
#   OCCPOS_VENV=DIR             virtual environment folder (default .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${OCCPOS_VENV:-.venv}"
PY="${PYTHON:-python3}"
MODE="${OCCPOS_SETUP:-full}"
LIST=0
for arg in "$@"; do
  case "$arg" in
    --demo) MODE=demo ;;
    --list) LIST=1 ;;
    *) echo "setup: unknown option $arg (expected --demo, --list)" >&2; exit 2 ;;
  esac
done
case "$MODE" in
  full|demo) ;;
  *) echo "setup: OCCPOS_SETUP must be 'full' or 'demo', got '$MODE'" >&2; exit 2 ;;
esac

TEST_APT_PACKAGES=(
  mosquitto mosquitto-clients                       # MQTT broker for edge node / aggregator tests
  chromium                                          # headless browser for the landmark picker test
  ffmpeg                                            # test video encoding
  gstreamer1.0-tools gstreamer1.0-plugins-base gstreamer1.0-plugins-good gstreamer1.0-plugins-bad
  gstreamer1.0-plugins-ugly gstreamer1.0-libav gstreamer1.0-rtsp gir1.2-gst-rtsp-server-1.0 python3-gi
)
# The demo reads the video with OpenCV's own FFmpeg (in the opencv wheel) and needs no Debian package here;
# scripts/demo.sh installs opencv-doc (the PETS video) itself when it has no other copy.
DEMO_APT_PACKAGES=()
if [ "$MODE" = demo ]; then
  APT_PACKAGES=("${DEMO_APT_PACKAGES[@]}")
  PIP_TARGET="."
else
  APT_PACKAGES=("${TEST_APT_PACKAGES[@]}")
  PIP_TARGET=".[dev]"
fi
if [ "$LIST" = 1 ]; then
  echo "apt: ${APT_PACKAGES[*]}"
  echo "pip: $PIP_TARGET"
  exit 0
fi

if [ "${OCCPOS_SKIP_APT:-0}" != "1" ] && [ "${#APT_PACKAGES[@]}" -gt 0 ]; then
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
"$VENV/bin/python" -m pip install -q -e "$PIP_TARGET"
echo "setup: ready, $MODE set ($("$VENV/bin/occpos" --version))" >&2
