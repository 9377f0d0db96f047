#!/usr/bin/env bash
# The main job on the embedded default: set up (scripts/setup.sh --demo: only what the demo uses), then track everyone in the PETS 2009 S2.L1
# video (View_001) with the shipped camera file calib/pets2009_view001.yaml, writing runs/demo/:
# positions.csv, positions.jsonl, summary.json, annotated.avi, map.png.
#
# Where the video comes from (nothing else is fetched):
#   1. $OCCPOS_DEMO_VIDEO, if set;
#   2. ../shared/data/pets2009-s2l1/video/vtest.avi (the project's shared data);
#   3. /usr/share/doc/opencv-doc/examples/data/vtest.avi (Debian/Ubuntu package opencv-doc, installed here
#      when missing and apt is allowed: it is the same PETS 2009 S2.L1 View_001 video);
#   4. otherwise a synthetic scene (scenes/crossing.yaml) is simulated and tracked instead, and the script says so.
# Extra arguments go to `occpos track` (e.g. --max-frames 100).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --demo
VENV="${OCCPOS_VENV:-.venv}"
OCC="$VENV/bin/occpos"
OUT="${OCCPOS_DEMO_OUT:-runs/demo}"
DEB_VIDEO=/usr/share/doc/opencv-doc/examples/data/vtest.avi
VIDEO="${OCCPOS_DEMO_VIDEO:-}"
if [ -z "$VIDEO" ] && [ -f ../shared/data/pets2009-s2l1/video/vtest.avi ]; then
  VIDEO=../shared/data/pets2009-s2l1/video/vtest.avi
fi
if [ -z "$VIDEO" ] && [ ! -f "$DEB_VIDEO" ] && [ "${OCCPOS_SKIP_APT:-0}" != "1" ]; then
  SUDO=""; [ "$(id -u)" = "0" ] || SUDO="sudo"
  echo "demo: installing Debian package opencv-doc for the PETS video (about 96 MB)" >&2
  ($SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
     opencv-doc >/dev/null) || echo "demo: could not install opencv-doc" >&2
fi
if [ -z "$VIDEO" ] && [ -f "$DEB_VIDEO" ]; then
  VIDEO="$DEB_VIDEO"
fi
if [ -n "$VIDEO" ]; then
  echo "demo: tracking $VIDEO -> $OUT" >&2
  # PETS S2.L1 was recorded at 7 frames/s although the AVI header says 10: timestamps (and speeds) use 7
  "$OCC" track "$VIDEO" --camera calib/pets2009_view001.yaml -o "$OUT" --overwrite --fps 7 --video --map "$@"
else
  echo "demo: the PETS video is not available here; running the synthetic scene scenes/crossing.yaml instead" >&2
  "$OCC" simulate scenes/crossing.yaml -o "$OUT/sim" --seed 0
  cam=$(ls "$OUT"/sim/*.yaml | grep -v scene.yaml | head -n 1)
  "$OCC" track --keypoints "${cam%.yaml}.jsonl" --camera "$cam" -o "$OUT" --overwrite --map "$@"
  "$OCC" evaluate "$OUT/positions.csv" --truth "$OUT/sim/truth.csv" -o "$OUT/report"
fi
echo "demo: outputs in $OUT" >&2
