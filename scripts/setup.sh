#!/usr/bin/env bash
# Idempotent set-up: the system packages (Open3D's libusb, headless chromium), a virtual environment in
# .venv, and hcnav installed into it (editable, with the test extra). Re-installs only when pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")/.."

# System packages: libusb (Open3D needs it) and Debian's chromium (headless, for the HTML report's
# screenshot test, tests/tools/test_eval_report.py). One apt-get update, only when one is missing.
missing=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || missing+=(libusb-1.0-0)
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]} (apt)"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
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
