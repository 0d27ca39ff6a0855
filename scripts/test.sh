#!/usr/bin/env bash
# The whole default test suite. Set-up first (idempotent). Extra arguments go to pytest.
# Timing-sensitive multi-process transport tests run first on an otherwise idle machine; the rest
# runs on two workers. Tests run in file order; HCNAV_SHUFFLE=SEED runs them shuffled with that seed
# (pytest-randomly, which also reseeds random and numpy per test), to show no test depends on
# another's order.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
export MPLBACKEND=Agg PYTHONHASHSEED=0
if [ -n "${HCNAV_SHUFFLE:-}" ]; then
  # pyproject's addopts less its "-p no:randomly"
  order=(-o "addopts=-p no:dash --import-mode=importlib" -p randomly "--randomly-seed=${HCNAV_SHUFFLE}")
  echo "test.sh: shuffled order, seed ${HCNAV_SHUFFLE}"
else
  order=()
fi
.venv/bin/python -m pytest -m "serial and not slow" -q "${order[@]}" "$@"
first=$?
[ $first -eq 5 ] && first=0  # no serial tests selected is fine
.venv/bin/python -m pytest -m "not serial and not slow" -n 2 -q "${order[@]}" "$@"
second=$?
[ $second -eq 5 ] && second=0
[ $first -eq 0 ] && [ $second -eq 0 ]
