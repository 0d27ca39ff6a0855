#!/usr/bin/env bash
# Idempotent set-up: the system library Open3D needs, a virtual environment in .venv, and hcnav
# installed into it (editable, with the test extra). Re-installs only when pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "setup: installing libusb-1.0-0 (needed by Open3D)"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

PY="${PYTHON:-python3}"
"$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' \
  || { echo "setup: hcnav needs Python >= 3.11 (found $("$PY" --version 2>&1))" >&2; exit 1; }
[ -x .venv/bin/python ] || { echo "setup: creating .venv"; "$PY" -m venv .venv; }

want="$(sha256sum pyproject.toml | cut -c1-16)"
if [ "$(cat .venv/.hcnav-installed 2>/dev/null || true)" != "$want" ]; then
  echo "setup: installing hcnav and its dependencies into .venv (first run takes a few minutes)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e '.[test]'
  echo "$want" > .venv/.hcnav-installed
fi

# The compiled 2 kHz path: compile (or load from the cache) before any test or host needs it, so a
# daemon's start-up never includes the first compilation (docs/compiled_2khz.md).
.venv/bin/python -c 'import robot_host.compiled.kernels' \
  || { echo "setup: the compiled 2 kHz path does not load (HCNAV_2KHZ=python runs the reference)" >&2; exit 1; }
