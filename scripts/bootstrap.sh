#!/usr/bin/env bash
# Create (or refresh) the project's virtual environment in .venv.
#
# - torch 2.13.0 (the CPU wheel where this machine has it) is installed first,
#   so that the range in pyproject.toml pulls nothing bigger;
# - the system library Open3D needs (libusb-1.0-0) is installed with apt-get
#   when it is missing and we are root on a Debian-like system;
# - then rposelib itself, editable, with the dev extra (jupyter, nbval, pytest,
#   hypothesis, ruff), the realsense extra (pyrealsense2, for recordings) and
#   the onnx extra (onnxruntime + onnx: the fastest CPU backend of the 2D CNN)
#   and the numba extra (the compiled lifting kernel and synthetic rasterizer); where a wheel of one of
#   those does not exist, without it (its tests then skip, Detector backend
#   "auto" falls back to TorchScript, lifting to its numpy path, rendering to Embree).
# A stamp file makes a second call cheap: it reinstalls only when
# pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PY=${PYTHON:-python3}
STAMP="$VENV/.rposelib-installed"

if [ ! -x "$VENV/bin/python" ]; then
    echo "[bootstrap] creating virtual environment in $VENV"
    "$PY" -m venv "$VENV"
fi

if [ -f "$STAMP" ] && [ "$STAMP" -nt pyproject.toml ]; then
    exit 0
fi

# System library for Open3D (Linux, Debian/Ubuntu).
if [ "$(uname -s)" = "Linux" ] && command -v dpkg >/dev/null 2>&1; then
    if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
        if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
            echo "[bootstrap] installing libusb-1.0-0 for Open3D"
            (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0) \
                || echo "[bootstrap] warning: could not install libusb-1.0-0; Open3D may fail to import"
        else
            echo "[bootstrap] warning: libusb-1.0-0 is missing; install it (sudo apt-get install libusb-1.0-0)"
        fi
    fi
fi

"$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null 2>&1 || true
if ! "$VENV/bin/python" -c 'import torch' >/dev/null 2>&1; then
    echo "[bootstrap] installing torch 2.13.0"
    "$VENV/bin/python" -m pip install -q torch==2.13.0 \
        || "$VENV/bin/python" -m pip install -q 'torch>=2.2,<2.15'
fi
echo "[bootstrap] installing rposelib and its dev extra (and the realsense, onnx and numba extras where wheels exist)"
"$VENV/bin/python" -m pip install -q -e '.[dev,realsense,onnx,numba]' \
    || "$VENV/bin/python" -m pip install -q -e '.[dev,onnx,numba]' \
    || "$VENV/bin/python" -m pip install -q -e '.[dev,onnx]' \
    || "$VENV/bin/python" -m pip install -q -e '.[dev,realsense]' \
    || "$VENV/bin/python" -m pip install -q -e '.[dev]'
"$VENV/bin/python" -m ipykernel install --sys-prefix --name python3 >/dev/null 2>&1 || true
touch "$STAMP"
echo "[bootstrap] done: $("$VENV/bin/python" -c 'import torch, open3d, rposelib; print("torch", torch.__version__, "open3d", open3d.__version__)')"
