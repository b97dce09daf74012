#!/usr/bin/env bash
# Creates scripts/.venv-ultra with ultralytics (pulls torch: large, several GB; NOT part of CI) plus
# py-motmetrics 1.4 for scoring. Used by scripts/mot_compare.sh.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-ultra"
py="${PYTHON:-python3}"
start=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  'ultralytics==8.4.*' 'lap>=0.5.12' 'motmetrics==1.4.*' 'numpy<2'
"$venv/bin/python" -c 'import ultralytics, motmetrics, numpy; print("ultralytics", ultralytics.__version__, "motmetrics", motmetrics.__version__, "numpy", numpy.__version__)'
echo "ultralytics venv ready in $(( $(date +%s) - start )) s: $venv"
