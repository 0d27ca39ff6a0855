#!/usr/bin/env bash
# A screenshot of the live view in Foxglove's 3D panel, from a recorded run replayed onto the bus.
#
#   scripts/screenshot_live_view.sh [RECORDING.mcap] [OUT.png]
#
# Defaults: out/demo/messages.mcap (written by `hcnav demo`), docs/figures/live_view_foxglove.png.
#
#   1. `hcnav view` serves the Foxglove WebSocket (foxglove-sdk) on a free loopback port, its Zenoh
#      session listening on another;
#   2. Foxglove Studio 1.48.0 (the MPL-licensed web build in the npm package @foxglove/studio-base)
#      runs in headless Debian Chromium (WebGL through SwiftShader, no GPU), with a layout of a 3D
#      panel and the speed and height plots, connected to that server;
#   3. `hcnav replay RECORDING --rate HCNAV_RATE` (default 4) publishes the recording onto the bus;
#   4. once the replay has ended and the scene has settled, Chromium saves the PNG.
# The bus is those two processes only (the view listens on a fresh port, scouting off), so the
# replayed control/cmd, which the plots show, reaches no robot.
#
# Studio 1.48 asks for the WebSocket subprotocol "foxglove.websocket.v1", and foxglove-sdk 0.30
# servers accept only "foxglove.sdk.v1" (a 400 otherwise); a relay of a few lines (Node `ws`)
# accepts the first and forwards every frame unchanged to the server under the second.
#
# Installs Debian's chromium (apt) if missing, and the npm packages into .cache/viewer.
#   HCNAV_RATE=R        replay time scale (default 4)
#   HCNAV_TOPICS=a,b    topics to replay (default: all but sensors/depth, which the 3D panel
#                       does not show)
#   HCNAV_SETTLE=S      seconds between the end of the replay and the screenshot (default 4)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"
PY="$ROOT/.venv/bin/python"
REC="${1:-out/demo/messages.mcap}"
OUT="$(realpath -m "${2:-docs/figures/live_view_foxglove.png}")"
RATE="${HCNAV_RATE:-4}"
TOPICS="${HCNAV_TOPICS:-state/robot,state/odom,map/grid,map/voxels,nav/local_plan,nav/reactive_plan,nav/global_path,nav/goal,events,health,control/cmd,clock}"
SETTLE="${HCNAV_SETTLE:-4}"
CACHE="$ROOT/.cache/viewer"
[[ -f "$REC" ]] || { echo "screenshot_live_view: no recording $REC (run hcnav demo, or name one)" >&2; exit 2; }
mkdir -p "$(dirname "$OUT")" "$CACHE/site"

# --- the viewer ---------------------------------------------------------------------------------
if ! command -v chromium >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium
fi
NPM_PKGS=(@foxglove/studio-base@1.48.0 react@17.0.2 react-dom@17.0.2 puppeteer-core@24.43.1 ws@8.23.2)
STAMP="$CACHE/installed.txt"
if [[ "$(cat "$STAMP" 2>/dev/null)" != "${NPM_PKGS[*]}" ]]; then
  [[ -f "$CACHE/package.json" ]] || echo '{"name": "hcnav-viewer-cache", "private": true}' >"$CACHE/package.json"
  # --ignore-scripts: puppeteer-core downloads nothing; Debian's chromium is the browser.
  npm install --prefix "$CACHE" --no-audit --no-fund --ignore-scripts "${NPM_PKGS[@]}"
  echo "${NPM_PKGS[*]}" >"$STAMP"
fi
ln -sfn ../node_modules "$CACHE/site/node_modules"

cat >"$CACHE/site/index.html" <<'EOF'
<!doctype html>
<html><head><meta charset="utf-8"><title>hcnav live view</title>
<style>html, body, #root { margin: 0; width: 100%; height: 100%; }</style></head>
<body><div id="root"></div>
<script src="node_modules/react/umd/react.production.min.js"></script>
<script src="node_modules/react-dom/umd/react-dom.production.min.js"></script>
<script>self.react = React; self["react-dom"] = ReactDOM;  // the bundle's UMD externals</script>
<script src="node_modules/@foxglove/studio-base/assets/index.js"></script>
<script src="boot.js"></script>
</body></html>
EOF

# Studio's App with settings and layouts held in memory; the connection comes from the URL
# (?ds=foxglove-websocket&ds.url=...), the layout from ?layoutId=hcnav.
cat >"$CACHE/site/boot.js" <<'EOF'
"use strict";
class MemorySettings {
  constructor(values) { this.values = new Map(Object.entries(values)); this.listeners = new Map(); }
  get(key) { return this.values.get(key); }
  async set(key, value) {
    this.values.set(key, value);
    for (const listener of this.listeners.get(key) ?? []) listener(value);
  }
  addChangeListener(key, listener) {
    if (!this.listeners.has(key)) this.listeners.set(key, new Set());
    this.listeners.get(key).add(listener);
  }
  removeChangeListener(key, listener) { this.listeners.get(key)?.delete(listener); }
}

class MemoryLayouts {
  constructor(layouts) { this.byId = new Map(layouts.map((layout) => [layout.id, layout])); }
  async list() { return [...this.byId.values()]; }
  async get(_namespace, id) { return this.byId.get(id); }
  async put(_namespace, layout) { this.byId.set(layout.id, layout); return layout; }
  async delete(_namespace, id) { this.byId.delete(id); }
  async importLayouts() {}
  async migrateUnnamespacedLayouts() {}
}

function plot(title, series) {
  return {
    foxglovePanelTitle: title,
    paths: series.map(([field, label]) => ({
      value: `/plot/speed_height.${field}`, label, enabled: true, timestampMethod: "receiveTime",
    })),
    showLegend: true, legendDisplay: "floating", isSynced: false, xAxisVal: "timestamp",
    showXAxisLabels: true, showYAxisLabels: true,
  };
}

const HCNAV_LAYOUT = {
  configById: {
    "3D!hcnav": {
      foxglovePanelTitle: "hcnav: map, robot, plans",
      followTf: "world", followMode: "follow-none",
      cameraState: {
        distance: 15, perspective: true, phi: 50, thetaOffset: -30, fovy: 45, near: 0.5, far: 5000,
        target: [0, 0, 0], targetOffset: [4.5, 0, 0], targetOrientation: [0, 0, 0, 1],
      },
      scene: {}, transforms: {}, layers: {}, publish: {}, imageMode: {},
      topics: {
        "/map/class": { visible: true, colorMode: "rgba-fields" },
        "/map/admissible_height": { visible: false, colorMode: "rgba-fields" },
        "/scene/map": { visible: true },
        "/scene/voxels": { visible: true },
        "/scene/robot": { visible: true },
        "/scene/plans": { visible: true },
      },
    },
    "Plot!speed": plot("speed [m/s]", [["planned_speed_mps", "planned |v| (control/cmd)"],
                                       ["actual_speed_mps", "actual |v| (state/robot)"]]),
    "Plot!height": plot("height [m]", [["planned_height_m", "planned q_z (control/cmd)"],
                                       ["actual_height_m", "actual walking height (state/robot)"],
                                       ["h_min_m", "h_min of the local plan"]]),
  },
  layout: {
    direction: "row", splitPercentage: 68, first: "3D!hcnav",
    second: { direction: "column", first: "Plot!speed", second: "Plot!height" },
  },
  globalVariables: {}, userNodes: {}, linkedGlobalVariables: [], playbackConfig: { speed: 1 },
};

(async () => {
  await self.initI18n();
  const now = new Date().toISOString();
  const layout = {
    id: "hcnav", name: "hcnav", permission: "CREATOR_WRITE",
    baseline: { data: HCNAV_LAYOUT, savedAt: now }, working: undefined, syncInfo: undefined,
  };
  const settings = new MemorySettings({
    colorScheme: "dark", "telemetry.telemetryEnabled": false, "telemetry.crashReportingEnabled": false,
    hideSignInPrompt: true, "ui.open-dialog-startup": false, "updates.enabled": false,
  });
  ReactDOM.render(React.createElement(self.App, {
    deepLinks: [location.href],
    appConfiguration: settings,
    dataSources: [new self.FoxgloveWebSocketDataSourceFactory()],
    layoutStorage: new MemoryLayouts([layout]),
    extensionLoaders: [],
    enableLaunchPreferenceScreen: false,
    enableGlobalCss: true,
  }), document.getElementById("root"));
})();
EOF

cat >"$CACHE/relay.js" <<'EOF'
// ws://127.0.0.1:LISTEN (subprotocol foxglove.websocket.v1) -> UPSTREAM (foxglove.sdk.v1), frames unchanged.
const WebSocket = require("ws");
const [listenPort, upstream] = process.argv.slice(2);
const OLD = "foxglove.websocket.v1", NEW = "foxglove.sdk.v1";
const server = new WebSocket.Server({
  host: "127.0.0.1", port: Number(listenPort),
  handleProtocols: (offered) => (offered.has(OLD) ? OLD : false),
});
server.on("connection", (client) => {
  const up = new WebSocket(upstream, [NEW]);
  const early = [];
  const close = () => { client.close(); up.close(); };
  up.on("open", () => { for (const [data, binary] of early.splice(0)) up.send(data, { binary }); });
  client.on("message", (data, binary) => {
    if (up.readyState === WebSocket.OPEN) up.send(data, { binary }); else early.push([data, binary]);
  });
  up.on("message", (data, binary) => { if (client.readyState === WebSocket.OPEN) client.send(data, { binary }); });
  client.on("close", close);
  up.on("close", close);
  client.on("error", close);
  up.on("error", (err) => { console.error(`relay: upstream ${upstream}: ${err.message}`); close(); });
});
server.on("listening", () => console.log(`relay: ws://127.0.0.1:${listenPort} -> ${upstream}`));
EOF

cat >"$CACHE/shoot.js" <<'EOF'
// Open the viewer, wait for the connection, run the replay, wait, save the screenshot.
const { spawn } = require("child_process");
const puppeteer = require("puppeteer-core");
const [url, out, settleS, ...replay] = process.argv.slice(2);
const sleep = (s) => new Promise((resolve) => setTimeout(resolve, s * 1000));

(async () => {
  const browser = await puppeteer.launch({
    executablePath: "/usr/bin/chromium", headless: true, protocolTimeout: 600000,
    args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--ignore-gpu-blocklist", "--window-size=1600,900"],
    defaultViewport: { width: 1600, height: 900 },
  });
  try {
    const page = await browser.newPage();
    page.on("pageerror", (err) => console.error(`viewer: page error: ${err}`));
    // The 3D panel's one-time "settings" hint is marked as already shown.
    await page.evaluateOnNewDocument(() => localStorage.setItem("studio.profile-data",
      JSON.stringify({ onboarding: { settingsTooltipShownForPanelTypes: ["3D", "Plot"] } })));
    await page.goto(url, { waitUntil: "load", timeout: 300000 });
    await page.waitForFunction(() => document.body.innerText.includes("/scene/robot"),
                               { timeout: 300000, polling: 500 });
    console.log("viewer: connected, channels advertised; replaying");
    const code = await new Promise((resolve) => {
      const child = spawn(replay[0], replay.slice(1), { stdio: "inherit" });
      child.on("exit", (c) => resolve(c));
    });
    if (code !== 0) throw new Error(`replay exited with ${code}`);
    await sleep(Number(settleS));
    const problems = await page.evaluate(() => document.body.innerText.includes("Connection failed"));
    if (problems) throw new Error("the viewer lost its connection");
    await page.screenshot({ path: out });
    console.log(`viewer: wrote ${out}`);
  } finally {
    await browser.close();
  }
})().catch((err) => { console.error(`viewer: ${err.message}`); process.exit(1); });
EOF

# --- the run ------------------------------------------------------------------------------------
read -r ZENOH_PORT WS_PORT RELAY_PORT HTTP_PORT < <("$PY" - <<'EOF'
import socket
socks = [socket.socket() for _ in range(4)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))
for s in socks:
    s.close()
EOF
)
zenoh_config() {  # $1: listen endpoints, $2: connect endpoints
  cat <<EOF
{ hcnav: { host: "operator", robot: "cassie", clock: "wall" },
  zenoh: { mode: "peer", listen: { endpoints: [$1] }, connect: { endpoints: [$2] },
           scouting: { multicast: { enabled: false }, gossip: { enabled: false } } },
  params: {} }
EOF
}
zenoh_config "\"tcp/127.0.0.1:$ZENOH_PORT\"" "" >"$CACHE/view.json5"
zenoh_config "" "\"tcp/127.0.0.1:$ZENOH_PORT\"" >"$CACHE/replay.json5"

PIDS=()
cleanup() {
  for pid in "${PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
}
trap cleanup EXIT
"$PY" -m hcnav.live_view --config "$CACHE/view.json5" --port "$WS_PORT" &
PIDS+=($!)
node "$CACHE/relay.js" "$RELAY_PORT" "ws://127.0.0.1:$WS_PORT" &
PIDS+=($!)
"$PY" -m http.server --bind 127.0.0.1 --directory "$CACHE/site" "$HTTP_PORT" >/dev/null 2>&1 &
PIDS+=($!)
sleep 2

URL="http://127.0.0.1:$HTTP_PORT/index.html?ds=foxglove-websocket&ds.url=ws://127.0.0.1:$RELAY_PORT&layoutId=hcnav"
NODE_PATH="$CACHE/node_modules" node "$CACHE/shoot.js" "$URL" "$OUT" "$SETTLE" \
  "$PY" -m hcnav.replay "$REC" --config "$CACHE/replay.json5" --rate "$RATE" --topics "$TOPICS"
