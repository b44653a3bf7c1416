#!/usr/bin/env bash
# Set up fingergait in ./.venv from the lock file (uv.lock), on a machine with only Python 3.11+.
#   ./setup.sh          the pipeline
#   ./setup.sh --test   also the system packages the tests use (headless Chromium, OSMesa)
set -euo pipefail
cd "$(dirname "$0")"
export UV_PYTHON_DOWNLOADS=never
if ! command -v uv >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check "uv==0.13.8"
fi
# The interpreter's real path: given a shim (pyenv's python3), uv sees another interpreter than the
# venv's on every run and rebuilds the whole venv (about a minute); given the real one, a re-run is a check.
uv sync --frozen --quiet --compile-bytecode --python "$(python3 -c 'import os, sys; print(os.path.realpath(sys.executable))')"
if [ "${1:-}" = "--test" ]; then
  missing=()
  command -v chromium >/dev/null 2>&1 || missing+=(chromium)
  [ -e /usr/lib/x86_64-linux-gnu/libOSMesa.so.8 ] || [ -e /usr/lib/aarch64-linux-gnu/libOSMesa.so.8 ] || missing+=(libosmesa6)
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ]; then
      apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
    else
      echo "setup.sh: install ${missing[*]} (Debian packages) for the browser and rendering tests" >&2
    fi
  fi
fi
