#!/usr/bin/env bash
# The identity bar WILDTRACK's annotations set for an online tracker: tracks the annotated positions
# themselves (perfect detections) with a constant-velocity filter and prints `sitetwin eval-3d`'s
# MOTA / IDF1 / ID switches for each setting (see wildtrack_bound.py). Not part of CI.
#
#   scripts/wildtrack_bound.sh            (SITETWIN_BIN=/path/to/sitetwin to use a prebuilt binary)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
bash "$here/mot_venv.sh" >&2
bin="${SITETWIN_BIN:-}"
if [ -z "$bin" ]; then
  (cd "$root" && cargo build --release --bin sitetwin >&2)
  bin="${CARGO_TARGET_DIR:-$root/target}/release/sitetwin"
fi
data="${SITETWIN_SHARED_DATA:-$root/../shared/data}/wildtrack"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin" wildtrack --data "$data" --out "$work/wt" > /dev/null
"$here/.venv-mot/bin/python" "$here/wildtrack_bound.py" "$work/wt/truth.jsonl" "$work/bound" | while read -r line; do
  case "$line" in
    *.jsonl) printf '%-18s ' "$(basename "$line" .jsonl | sed 's/^bound-//')"
             "$bin" eval-3d --planar --truth "$work/wt/truth.jsonl" --objects "$line" | grep '^MOTA' ;;
    *) echo "$line" ;;
  esac
done
