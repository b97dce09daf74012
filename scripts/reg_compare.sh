#!/usr/bin/env bash
# Registration comparison: Open3D 0.20's tutorial pipeline vs `sitetwin register`, same pairs, same
# machine, same run. Prints pose errors (rotation angle of GT^-1*T, source-centroid displacement)
# and per-stage time ratios. Not part of CI (it installs Open3D and takes minutes).
#
#   scripts/reg_compare.sh [--quick]      (--quick skips the 0.1 m-voxel SERC run)
#   scripts/reg_compare.sh --only NAME:VOXEL [--start identity]   (one pair, one start; NAME is a
#       folder under DATA/registration/ with source.{ply,laz}, target.* and gt_source_to_target.txt)
#   SITETWIN_BIN=/path/to/sitetwin scripts/reg_compare.sh   (use a prebuilt binary)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
"$here/reg_venv.sh"
"$here/.venv-o3d/bin/python" -c "import laspy, lazrs" 2>/dev/null || "$here/.venv-o3d/bin/pip" install -q "laspy[lazrs]" >&2
# SITETWIN_BIN=path skips the build (e.g. a binary built from another checkout).
bin="${SITETWIN_BIN:-}"
if [ -z "$bin" ]; then
  target_dir="${CARGO_TARGET_DIR:-$root/target}"
  (cd "$root" && cargo build --release --bin sitetwin >&2)
  bin="$target_dir/release/sitetwin"
fi
data="${SITETWIN_SHARED_DATA:-$root/../shared/data}"
exec "$here/.venv-o3d/bin/python" "$here/reg_compare.py" --bin "$bin" --data "$data" "$@"
