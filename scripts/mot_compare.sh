#!/usr/bin/env bash
# MOT15 comparison of sitetwin's tracker with ultralytics' BOTSORT and BYTETracker (same det.txt,
# no images), all scored by py-motmetrics. Needs the large ultralytics venv (torch): NOT part of CI.
# Usage: bash scripts/mot_compare.sh [extra args for mot_compare.py]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
venv="$here/.venv-ultra"
[ -x "$venv/bin/python" ] || bash "$here/mot_compare_venv.sh"
# SITETWIN_BIN=path uses an existing release binary instead of building one.
if [ -z "${SITETWIN_BIN:-}" ]; then
  target="${CARGO_TARGET_DIR:-$root/target}"
  (cd "$root" && cargo build --release --quiet --bin sitetwin)
  SITETWIN_BIN="$target/release/sitetwin"
fi
cd "$here"
exec "$venv/bin/python" mot_compare.py --sitetwin "$SITETWIN_BIN" "$@"
