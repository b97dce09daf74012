#!/usr/bin/env bash
# Upload benchmark (not part of CI): a large uncompressed LAS is POSTed over loopback with curl to a
# release server on a temporary data directory; prints the end-to-end rate of the 201 (transfer +
# fsync + validating pass), the server's peak RSS, and the time of the background LAZ copy.
# Usage: scripts/bench_upload.sh [SIZE_BYTES=2000000000] [RUNS=3]
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-2000000000}
runs=${2:-3}
work=$(mktemp -d /tmp/sitetwin-bench.XXXXXX)
server=""
trap '[ -n "$server" ] && kill $server 2>/dev/null; rm -rf "$work"' EXIT

cargo build --release --quiet --bin sitetwin --example make_las
tdir=${CARGO_TARGET_DIR:-target}
bin=$tdir/release/sitetwin
points=$("$tdir/release/examples/make_las" "$work/big.las" "$size")
bytes=$(stat -c %s "$work/big.las")
echo "file: $bytes bytes, $points points (LAS 1.2, point format 3)"

port=$((20000 + RANDOM % 20000))
$bin serve --no-auth --bind 127.0.0.1:$port --data-dir "$work/data" --log warn &
server=$!
for _ in $(seq 100); do curl -sf localhost:$port/healthz >/dev/null && break; sleep 0.1; done
site=$(curl -sf -H 'content-type: application/json' localhost:$port/api/v1/sites -d '{"name":"bench"}' | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')

rates=()
for r in $(seq "$runs"); do
  out=$(curl -s -o "$work/resp.json" -w "%{http_code} %{time_total}" -X POST -H "Expect:" -T "$work/big.las" \
        "localhost:$port/api/v1/sites/$site/clouds?name=run$r")
  code=${out% *}; secs=${out#* }
  [ "$code" = 201 ] || { echo "upload $r answered $code: $(cat "$work/resp.json")"; exit 1; }
  rate=$(python3 -c "print(f'{$bytes/$secs/1e6:.0f}')")
  rates+=("$rate")
  cid=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["id"])' "$work/resp.json")
  t0=$(date +%s.%N)
  while :; do
    state=$(curl -s localhost:$port/api/v1/sites/$site/clouds/$cid | python3 -c 'import json,sys; print(json.load(sys.stdin)["processing"]["laz"]["state"])')
    [ "$state" = ready ] || [ "$state" = failed ] && break
    sleep 0.2
  done
  t1=$(date +%s.%N)
  laz=$(curl -s localhost:$port/api/v1/sites/$site/clouds/$cid | python3 -c 'import json,sys; print(json.load(sys.stdin)["processing"]["laz"].get("bytes"))')
  echo "run $r: 201 after ${secs}s = ${rate} MB/s; LAZ copy $state in $(python3 -c "print(f'{$t1-$t0:.1f}')")s ($laz bytes)"
  curl -s -X DELETE localhost:$port/api/v1/sites/$site/clouds/$cid >/dev/null
done
hwm=$(awk '/VmHWM/ {print $2}' /proc/$server/status)
median=$(printf '%s\n' "${rates[@]}" | sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
echo "median upload rate: ${median} MB/s over $runs runs; server peak RSS: $((hwm / 1024)) MB"
