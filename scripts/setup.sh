#!/usr/bin/env bash
# Set up unograsp in ./.venv from scratch (idempotent).
#   bash scripts/setup.sh          core + simulation, robot, learned, the dataset export and the report's plots:
#                                  enough for `unograsp demo` and every command of the README
#   bash scripts/setup.sh --dev    everything the test suite exercises (adds torch, transformers, TRL, Ray, API clients)
set -euo pipefail
cd "$(dirname "$0")/.."
dev=0
[ "${1:-}" = "--dev" ] && dev=1
# One line per step as it starts (the pip steps run for minutes with -q).
steps=4
[ "$dev" = 1 ] && steps=5
n=0
step() { n=$((n + 1)); echo "[$n/$steps] $*"; }

# Headless OpenGL for MuJoCo rendering on the CPU (Mesa EGL, OSMesa as fallback).
step "checking headless OpenGL packages (Mesa EGL, OSMesa)"
gl_pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libosmesa6"
missing=""
for p in $gl_pkgs; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
# shellcheck source=scripts/apt_wait.sh
. scripts/apt_wait.sh  # apt_retry: waits for another apt/dpkg process instead of failing
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing Debian packages:$missing"
    (apt_retry apt-get -o DPkg::Lock::Timeout=$APT_WAIT_S update -qq \
      && DEBIAN_FRONTEND=noninteractive apt_retry apt-get -o DPkg::Lock::Timeout=$APT_WAIT_S install -y -qq $missing) >/dev/null
  else
    echo "warning: headless GL packages missing:$missing (install them as root: apt-get install$missing)" >&2
  fi
fi

step "creating .venv"
[ -x .venv/bin/python ] || python3 -m venv .venv
pip=".venv/bin/python -m pip"
# Pinned to the versions known to work together (regenerate on purpose, see the file).
pins="-c scripts/constraints.txt"
step "upgrading pip"
$pip install -q --upgrade pip
if [ "$dev" = 1 ]; then
  # torch first and pinned, so that nothing pulls a multi-GB build from the index.
  step "installing torch and torchvision (a large download: minutes)"
  $pip install -q $pins "torch==2.14.1" "torchvision==0.29.1"
  step "installing unograsp with every extra the tests use (minutes)"
  $pip install -q $pins -e ".[sim,robot,learned,ray,train,datasets,plots,openai,gemini,test]"
else
  step "installing unograsp with the simulation, robot, learned, datasets and plots extras (minutes)"
  $pip install -q $pins -e ".[sim,robot,learned,datasets,plots]"
fi
echo "unograsp is set up in .venv ($(.venv/bin/python -c 'import unograsp; print(unograsp.__version__)'))"
echo "run it as .venv/bin/unograsp, or once per shell: source .venv/bin/activate (then plain unograsp)"
