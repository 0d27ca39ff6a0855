#!/usr/bin/env bash
# The whole default test suite. Set-up first (idempotent). Extra arguments go to pytest.
# Timing-sensitive multi-process transport tests run first on an otherwise idle machine; the rest
# runs on two workers.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
export MPLBACKEND=Agg PYTHONHASHSEED=0
.venv/bin/python -m pytest -m "serial and not slow" -q "$@"
first=$?
[ $first -eq 5 ] && first=0  # no serial tests selected is fine
.venv/bin/python -m pytest -m "not serial and not slow" -n 2 -q "$@"
second=$?
[ $second -eq 5 ] && second=0
[ $first -eq 0 ] && [ $second -eq 0 ]
