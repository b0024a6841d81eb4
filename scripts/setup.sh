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
UV_PYTHON="$PY" .tools/bin/uv sync --locked --extra dev --quiet
