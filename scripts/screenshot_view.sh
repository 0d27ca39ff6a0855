#!/usr/bin/env bash
# The README picture of the view, taken from a real run.
#
#   scripts/screenshot_view.sh [OUT.png] [SECONDS]
#
# Starts the three hosts on loopback (`hcnav up` on a free port base), records SECONDS (default 20)
# of their traffic with `hcnav record`, stops them, then draws the end of the recording with
# `hcnav view --snapshot REC --png OUT` (default docs/img/live_view.png). The recording is kept
# beside the picture (OUT with .mcap) so the same run can be opened in Foxglove.
#   HCNAV_GOAL="X Y"           also send this navigation goal once recording has started
#   HCNAV_RECORDING=FILE.mcap  skip the run and draw this recording
#   HCNAV_AT=S                 draw S seconds after the first message instead of the end
#
# Why a matplotlib drawing and not a screenshot of Foxglove: the Foxglove app is not installable
# offline (no browser build, no desktop package here), so the picture is drawn from the same
# recording and the same view state the live Foxglove scene uses (hcnav/view_state.py).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
OUT="${1:-docs/img/live_view.png}"
SECS="${2:-20}"
[[ "$SECS" =~ ^[1-9][0-9]*$ ]] || { echo "screenshot_view: SECONDS must be a positive integer, got '$SECS'" >&2; exit 2; }
mkdir -p "$(dirname "$OUT")"
export MPLBACKEND=Agg
AT_ARGS=()
[[ -n "${HCNAV_AT:-}" ]] && AT_ARGS=(--at "$HCNAV_AT")

if [[ -n "${HCNAV_RECORDING:-}" ]]; then
  exec "$PY" -m hcnav.live_view --snapshot "$HCNAV_RECORDING" --png "$OUT" "${AT_ARGS[@]}"
fi

REC="${OUT%.*}.mcap"
PORT_BASE="$("$PY" - <<'EOF'
import random, socket
def free(port):
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True
rng = random.Random()
for _ in range(200):
    base = rng.randrange(20000, 60000)
    if all(free(base + i) for i in range(4)):
        print(base)
        break
EOF
)"
[[ -n "$PORT_BASE" ]] || { echo "screenshot_view: no free loopback ports" >&2; exit 1; }

"$PY" -m hcnav.cli up --port-base "$PORT_BASE" --duration $((SECS + 8)) &
UP_PID=$!
trap 'kill -TERM "$UP_PID" 2>/dev/null || true' EXIT
sleep 4  # hosts come up and find each other
if [[ -n "${HCNAV_GOAL:-}" ]]; then
  # shellcheck disable=SC2086
  (sleep 2 && "$PY" -m hcnav.cli goal $HCNAV_GOAL --port-base "$PORT_BASE") &
fi
"$PY" -m hcnav.record --port-base "$PORT_BASE" --duration "$SECS" --out "$REC"
kill -TERM "$UP_PID" 2>/dev/null || true
wait "$UP_PID" || true
trap - EXIT
"$PY" -m hcnav.live_view --snapshot "$REC" --png "$OUT" "${AT_ARGS[@]}"
echo "recording: $REC"
