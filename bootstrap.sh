#!/usr/bin/env bash
# Set up lagcons from scratch on a fresh Debian-like machine:
#   - a virtual environment in .venv with lagcons (editable) and its test tools;
#   - Debian's chromium, used by the tests that render the MeshCat page
#     (installed only when missing and when we are allowed to: root or sudo).
# Safe to run twice.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test]'
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  elif command -v sudo >/dev/null 2>&1; then
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "bootstrap: chromium is not installed and cannot be installed here; the browser tests will be skipped" >&2
  fi
fi
echo "bootstrap: ready ($(.venv/bin/python -c 'import lagcons; print("lagcons", lagcons.__version__)'))"
