#!/usr/bin/env bash
# Creates scripts/.venv-pnp with OpenCV (headless) + NumPy, the reference our calibration is
# cross-checked against (tracking/tests/pnp_vs_opencv.rs runs scripts/pnp_crosscheck.py in it).
# Usage: bash scripts/pnp_crosscheck.sh            (idempotent; re-running only re-checks the install)
#        bash scripts/pnp_crosscheck.sh CASES.json (also runs the cross-check on a cases file)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-pnp"
py="${PYTHON:-python3}"
start=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  'opencv-python-headless>=4.8' 'numpy'
"$venv/bin/python" -c 'import cv2, numpy; print("opencv", cv2.__version__, "numpy", numpy.__version__)'
echo "pnp venv ready in $(( $(date +%s) - start )) s: $venv"
if [ $# -ge 1 ]; then
  "$venv/bin/python" "$here/pnp_crosscheck.py" "$1"
fi
