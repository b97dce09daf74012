#!/usr/bin/env bash
# Creates scripts/.venv-hota with TrackEval (PyPI `trackeval`, needs NumPy >= 2, so it cannot share
# .venv-mot with py-motmetrics 1.4). Used by tracking/tests/hota_vs_trackeval.rs when present.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-hota"
py="${PYTHON:-python3}"
start=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check 'trackeval==1.3.*'
"$venv/bin/python" -c 'import trackeval, numpy; print("trackeval ok, numpy", numpy.__version__)'
echo "hota venv ready in $(( $(date +%s) - start )) s: $venv"
