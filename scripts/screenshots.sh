#!/usr/bin/env bash
# Headless-browser screenshots of a report: its index.html and one robot scenario page, to look at.
#   bash scripts/screenshots.sh REPORT_DIR [OUT_DIR]
# REPORT_DIR is what `unograsp report --out REPORT_DIR [--robot RUN]` wrote; the PNGs go to OUT_DIR
# (default REPORT_DIR/screenshots). Needs Debian's chromium (as root: apt-get install chromium).
# Not part of CI: it is a way to see what a reader sees.
set -euo pipefail
report="${1:?usage: bash scripts/screenshots.sh REPORT_DIR [OUT_DIR]}"
out="${2:-$report/screenshots}"
[ -f "$report/index.html" ] || { echo "screenshots: $report/index.html not found (run unograsp report first)" >&2; exit 2; }
browser="$(command -v chromium || command -v chromium-browser || true)"
if [ -z "$browser" ]; then
  echo "screenshots: no chromium found; install it (as root: apt-get install chromium)" >&2
  exit 2
fi
mkdir -p "$out"
shot() {  # shot PAGE PNG HEIGHT: a 1400-pixel-wide window HEIGHT pixels tall (the page beyond it is cut)
  "$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --allow-file-access-from-files \
    --window-size="1400,$3" --screenshot="$2" "file://$(realpath "$1")" >/dev/null 2>&1
  echo "wrote $2"
}
shot "$report/index.html" "$out/index.png" 14000  # tall: the robot section comes last
page="$(ls "$report"/robot/run*_*.html 2>/dev/null | head -n 1 || true)"
if [ -n "$page" ]; then
  shot "$page" "$out/scenario.png" 3000
else
  echo "screenshots: no scenario page under $report/robot (add --robot RUN to unograsp report)" >&2
fi
