#!/usr/bin/env bash
# Page-load benchmark (not part of CI): `sitetwin demo` (release build) on a private port and data
# directory, then the viewer loaded RUNS times in headless Debian chromium, each in a fresh browser
# context; prints each load's time from navigation start to the first full view
# (window.sitetwin.firstFullViewMs: sites listed, the map at its finest level, cameras, live
# websocket connected), their median and p90 against the 2 s target, and the points drawn.
# Usage: scripts/bench_viewer.sh [RUNS=10]
# A fresh data directory makes the demo seed its site first (minutes: synthetic site, registrations);
# set SITETWIN_BENCH_DATA=DIR to keep and reuse one between runs.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-10}
work=$(mktemp -d /tmp/sitetwin-bench-viewer.XXXXXX)
data=${SITETWIN_BENCH_DATA:-$work/data}
server=""
trap '[ -n "$server" ] && kill $server 2>/dev/null && wait $server 2>/dev/null; rm -rf "$work"' EXIT

command -v node >/dev/null || { echo "node is needed"; exit 1; }
[ -x "${SITETWIN_CHROMIUM:-/usr/bin/chromium}" ] || { echo "chromium is needed: apt-get install chromium (or set SITETWIN_CHROMIUM)"; exit 1; }
[ -d tests/web/node_modules/playwright-core ] || PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --prefix tests/web --no-audit --no-fund --loglevel=error
cargo build --release --quiet --bin sitetwin
bin=${CARGO_TARGET_DIR:-target}/release/sitetwin

port=$((20000 + RANDOM % 20000))
"$bin" demo --bind 127.0.0.1:$port --data-dir "$data" --log warn 2>"$work/demo.log" &
server=$!
echo "demo on 127.0.0.1:$port (data $data; log $work/demo.log)"
node tests/web/bench_viewer.mjs "http://127.0.0.1:$port" "$runs" || { echo "demo log:"; tail -n 20 "$work/demo.log"; exit 1; }
