#!/usr/bin/env bash
# Set-up on a fresh Debian/Ubuntu machine, idempotent: the off-screen GL libraries (EGL and
# OSMesa, Mesa's Vulkan driver for headless Rerun screenshots), a virtual environment in .venv,
# and pixel_fans with its pinned dependencies.
#
# robosuite 1.5.2 is installed with --no-deps: its `mink` dependency pins numpy<2, which drags
# rerun-sdk below the 0.41 the project uses; nothing the project runs imports mink, and what
# robosuite does import is listed in pyproject.toml.
set -euo pipefail
cd "$(dirname "$0")/.."

debian_packages=(libegl1 libgl1 libgl1-mesa-dri libosmesa6 mesa-vulkan-drivers)
missing=()
if command -v dpkg >/dev/null; then
  for package in "${debian_packages[@]}"; do
    dpkg -s "$package" >/dev/null 2>&1 || missing+=("$package")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    echo "setup: installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    sudo apt-get update -qq
    sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: missing Debian packages ${missing[*]}; run: sudo apt-get install -y ${missing[*]}" >&2
  fi
fi

python=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$python" -m venv .venv
pip=(.venv/bin/python -m pip -q --disable-pip-version-check)
"${pip[@]}" install torch==2.13.0   # first and pinned: an unpinned torch pulls a multi-GB build
"${pip[@]}" install -e '.[test]'
"${pip[@]}" install --no-deps robosuite==1.5.2
echo "setup: done (.venv/bin/python -m pixel_fans.envs lists the tasks)"
