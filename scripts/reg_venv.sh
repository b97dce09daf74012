#!/usr/bin/env bash
# Creates scripts/.venv-o3d with Open3D 0.20 and numpy (the reference for the registration
# comparison and the FPFH fixture). Idempotent: does nothing when the venv already imports open3d.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-o3d"
if ! dpkg -s libusb-1.0-0 >/dev/null 2>&1; then
  # Open3D 0.20's wheel links libusb-1.0 even when no device is used.
  (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >&2
fi
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import open3d" >/dev/null 2>&1; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip >&2
"$venv/bin/pip" install -q "open3d==0.20.*" numpy >&2
"$venv/bin/python" -c "import open3d; print('open3d', open3d.__version__)" >&2
