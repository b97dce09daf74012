#!/usr/bin/env bash
# Independent re-read of a synthetic scenario with laspy (lazrs) and numpy. Creates
# scripts/.venv-synth on first use. Generates a `small` seed-1 scenario when no directory is given.
# Usage: scripts/synth_crosscheck.sh [SCENARIO_DIR]   (honours CARGO_TARGET_DIR)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
venv="$here/.venv-synth"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q --disable-pip-version-check 'laspy[lazrs]' numpy
dir="${1:-}"
if [ -z "$dir" ]; then
  dir="$(mktemp -d)/synth-small-seed1"
  target="${CARGO_TARGET_DIR:-$root/target}"
  (cd "$root" && cargo build -q --release --bin sitetwin)
  "$target/release/sitetwin" synth --out "$dir" --seed 1 --quiet > /dev/null
fi
"$venv/bin/python" "$here/synth_crosscheck.py" "$dir"
