#!/usr/bin/env bash
# Renders docs/images/hanging-cloth.png: the main job's recording, opened in the Rerun viewer with
# no display (a virtual X server; Mesa's software Vulkan renders on a machine without a GPU).
#   apt-get install -y xvfb mesa-vulkan-drivers libgl1-mesa-dri   # once (Debian / Ubuntu)
#   bash docs/images/make_screenshot.sh [OUT.png]
# The viewer needs --window-size with --screenshot-to; the virtual screen is larger than the window
# so that the pointer (at the screen's centre) lies outside it and no hover tooltip is drawn.
set -euo pipefail
out=$(realpath -m "${1:-$(dirname "$0")/hanging-cloth.png}")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export RERUN_ANALYTICS=0
(cd "$work" && particledyn run hanging-cloth --out cloth.rrd --quiet)
xvfb-run -a -s "-screen 0 3200x2000x24" \
  rerun "$work/cloth.rrd" --window-size 1200x800 --screenshot-to "$out"
echo "wrote $out"
