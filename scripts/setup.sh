#!/usr/bin/env bash
# Creates .venv with Python 3.12 and installs the locked dependencies (uv.lock).
# Idempotent: a second run only checks that the environment matches the lock.
set -euo pipefail
cd "$(dirname "$0")/.."

find_python312() {
  local c
  for c in "${PYTHON:-}" python3.12 "$HOME"/.pyenv/versions/3.12*/bin/python3.12 \
           /usr/local/bin/python3.12 /usr/bin/python3.12; do
    if [ -n "$c" ] && "$c" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; then
      command -v "$c"
      return 0
    fi
  done
  echo "error: Python 3.12 not found. Install it (e.g. 'pyenv install 3.12', 'apt install python3.12'," >&2
  echo "       or 'uv python install 3.12') or point PYTHON=/path/to/python3.12." >&2
  return 1
}

PY=$(find_python312)
UV_VERSION=0.13.14
if [ ! -x .tools/bin/uv ]; then
  "$PY" -m venv .tools
  .tools/bin/pip install --quiet --disable-pip-version-check "uv==${UV_VERSION}"
fi
# teleop: pynput for chopsticks_keyboard and its test under a virtual display (evdev, one of its
# dependencies, builds from source: it needs a C compiler). ray: reproduce --jobs=ray and its test.
# --compile-bytecode: the installed modules' .pyc written once here (about a minute on 2 cores, the
# first time only). Without them a process where PYTHONDONTWRITEBYTECODE is set (as on the project's
# machines) compiles every module it imports, each time: `import lerobot_chopsticks` took 12-14 s of
# CPU instead of 5, in every CLI, worker and test process.
UV_PYTHON="$PY" .tools/bin/uv sync --locked --extra dev --extra teleop --extra ray --extra hardware --quiet --compile-bytecode

apt_install() {  # quietly, as root or with sudo; nothing where there is no apt-get
  command -v apt-get >/dev/null || return 0
  local sudo
  sudo=$([ "$(id -u)" -eq 0 ] || echo sudo)
  $sudo apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}

# torchcodec, LeRobot's default video decoder, needs FFmpeg's shared libraries (major 4 to 8);
# without them every LeRobot process logs ~100 lines of load errors before falling back to PyAV.
# Debian/Ubuntu's ffmpeg package brings them (5 on Debian 12, 6 on Ubuntu 24.04, 7 on Debian 13).
if ! .venv/bin/python -c "import torchcodec" >/dev/null 2>&1; then
  echo "installing FFmpeg's shared libraries for torchcodec (apt-get install ffmpeg)" >&2
  apt_install ffmpeg
  if ! .venv/bin/python -c "import torchcodec" >/dev/null 2>&1; then
    echo "error: torchcodec cannot load FFmpeg; install FFmpeg 4-8 with its shared libraries" >&2
    echo "       (e.g. 'apt install ffmpeg', 'dnf install ffmpeg-free', 'brew install ffmpeg')." >&2
    exit 1
  fi
fi

# The viewer and keyboard tests (tests/test_viewer_display.py) run under a virtual X display:
# Xvfb with Mesa's software OpenGL for MuJoCo's viewer window, xdotool to type the keys.
if ! command -v Xvfb >/dev/null || ! command -v xdotool >/dev/null; then
  echo "installing a virtual display for the viewer tests (apt-get install xvfb xdotool libgl1-mesa-dri)" >&2
  apt_install xvfb xdotool libgl1-mesa-dri
  if ! command -v Xvfb >/dev/null || ! command -v xdotool >/dev/null; then
    echo "error: the viewer tests need Xvfb and xdotool; install them" >&2
    echo "       (e.g. 'apt install xvfb xdotool', 'dnf install xorg-x11-server-Xvfb xdotool')." >&2
    exit 1
  fi
fi
