#!/usr/bin/env bash
# Creates scripts/.venv-onnx: the ONNX Runtime shared library the Rust detector loads at run time (ort's
# `load-dynamic`, so nothing is downloaded at build time), plus the Python side of the detector tests:
# `onnx` to build the tiny test models (scripts/make_test_models.py), onnxruntime + NumPy + OpenCV for
# the reference pre/post-processing (scripts/yolo_reference.py).
# Prints the path of onnxruntime/capi/libonnxruntime.so.* and writes it to scripts/.venv-onnx/ORT_LIB,
# where tracking/tests/detector_vs_numpy.rs, the benchmark and the server look for it.
# Usage: bash scripts/onnx_venv.sh        (idempotent; a re-run only re-checks the install)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv-onnx"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
# A re-run skips pip when the pinned versions are already importable (pip's own resolve takes seconds).
if ! "$venv/bin/python" -c 'import onnx, onnxruntime, numpy, cv2; assert onnxruntime.__version__.startswith("1.31")' 2>/dev/null; then
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    'onnx==1.23.*' 'onnxruntime==1.31.*' 'numpy==2.*' 'opencv-python-headless==5.*'
fi
lib="$("$venv/bin/python" - <<'PY'
import glob, os, onnxruntime
capi = os.path.join(os.path.dirname(onnxruntime.__file__), "capi")
libs = sorted(glob.glob(os.path.join(capi, "libonnxruntime.so.*")))
if not libs:
    raise SystemExit(f"no libonnxruntime.so.* in {capi}")
print(libs[0])
PY
)"
printf '%s\n' "$lib" > "$venv/ORT_LIB"
echo "$lib"
