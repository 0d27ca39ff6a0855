#!/usr/bin/env bash
# The main job. Set-up first (idempotent), then `hcnav demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MPLBACKEND=Agg
exec .venv/bin/hcnav demo "$@"
