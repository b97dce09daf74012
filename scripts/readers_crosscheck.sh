#!/usr/bin/env bash
# Independent cross-check of our point-cloud readers against laspy (with the lazrs LAZ backend)
# and a numpy decode of the binary PLYs: counts, bounds and a hash of the quantised points for
# every real LAS/LAZ/PLY test file. Creates scripts/.venv-readers on first use.
# Usage: scripts/readers_crosscheck.sh   (honours CARGO_TARGET_DIR and SITETWIN_SHARED_DATA)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
venv="$here/.venv-readers"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q --disable-pip-version-check 'laspy[lazrs]' numpy
data="${SITETWIN_SHARED_DATA:-$root/../shared/data}"
target="${CARGO_TARGET_DIR:-$root/target}"
(cd "$root" && cargo build -q --release -p sitetwin-registration --example dump_summary)
"$venv/bin/python" "$here/readers_crosscheck.py" --dump "$target/release/examples/dump_summary" --data "$data"
