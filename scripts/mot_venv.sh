#!/usr/bin/env bash
# Creates scripts/.venv-mot with py-motmetrics 1.4 (needs NumPy < 2), the reference our `eval-mot`
# is cross-checked against (tracking/tests/eval_mot_vs_motmetrics.rs). Small: no torch.
# Usage: bash scripts/mot_venv.sh        (idempotent; re-running only re-checks the install)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-mot"
py="${PYTHON:-python3}"
start=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  'motmetrics==1.4.*' 'numpy<2' 'pandas<2.3' 'scipy<1.14'
"$venv/bin/python" -c 'import motmetrics, numpy; print("motmetrics", motmetrics.__version__, "numpy", numpy.__version__)'
echo "mot venv ready in $(( $(date +%s) - start )) s: $venv"
