#!/usr/bin/env bash
# One-command set-up on Debian/Ubuntu: system packages, a virtual environment
# in .venv, the project with its test and optional extras. Then, unless --no-run is given,
# it opens the studio on the built-in demo (without a display: makes the demo dance).
set -euo pipefail
cd "$(dirname "$0")/.."

SYSTEM_PACKAGES=(libgl1 libegl1 libfontconfig1 libglib2.0-0 libdbus-1-3
  libxkbcommon-x11-0 libxcb-cursor0 libxcb-icccm4 libxcb-image0 libxcb-keysyms1
  libxcb-render-util0 libxcb-shape0 libportaudio2 xvfb python3-venv
  jackd2)  # jackd2: the GUI tests play through a JACK dummy server

missing=()
for p in "${SYSTEM_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
stamp=.venv/.choreo-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e '.[test]'
  # the optional extras (the learned beat tracker); without them the studio falls back to librosa
  .venv/bin/python -m pip install -q -e '.[test,all]' ||
    echo "setup: the optional extras did not install; beat tracking falls back to librosa" >&2
  touch "$stamp"
fi

if [ "${1:-}" != "--no-run" ]; then
  if [ -n "${DISPLAY:-}${WAYLAND_DISPLAY:-}" ]; then
    .venv/bin/choreo demo --prepare  # the first launch then opens at once
    exec .venv/bin/choreo-studio
  fi
  echo "no display: making the demo dance on the command line instead of opening the studio" >&2
  exec .venv/bin/choreo demo
fi
