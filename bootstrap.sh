#!/usr/bin/env bash
# Set up lagcons from scratch on a fresh Debian-like machine:
#   - a virtual environment in .venv with lagcons (editable) and its test tools;
#   - Debian's chromium, used by the tests that render the MeshCat page
#     (installed only when missing and when we are allowed to: root or sudo).
# Safe to run twice. Prints each step as it goes (the install takes 1-2 minutes).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
say() { echo "bootstrap: $*"; }
# pip's own lines, less the noise (already-satisfied requirements, ignored local indexes)
quiet_pip() {
  "$@" 2>&1 | { grep --line-buffered -v -E "^(Requirement already satisfied|WARNING: Location .* is ignored|Looking in )" || true; } | sed -u 's/^/  /'
}
if [ ! -x .venv/bin/python ]; then
  say "creating the virtual environment .venv ($("$PY" --version))"
  "$PY" -m venv .venv
fi
say "upgrading pip"
quiet_pip .venv/bin/python -m pip install --progress-bar off --upgrade pip
say "installing lagcons (editable) with Pinocchio, example-robot-data, MeshCat and the test tools (1-2 minutes on a fresh machine)"
quiet_pip .venv/bin/python -m pip install --progress-bar off -e '.[test]'
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    say "installing Debian's chromium for the browser tests (about 30 s)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  elif command -v sudo >/dev/null 2>&1; then
    say "installing Debian's chromium for the browser tests (sudo; about 30 s)"
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    say "chromium is not installed and cannot be installed here; the browser tests will be skipped" >&2
  fi
else
  say "chromium found: $(command -v chromium)"
fi
say "ready ($(.venv/bin/python -c 'import lagcons; print("lagcons", lagcons.__version__)'))"
