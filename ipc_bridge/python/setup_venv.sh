#!/usr/bin/env bash
# Creates (or reuses) a Python virtual environment with the pinned iceoryx2 wheel from PyPI
# (the version of the Rust side, see ipc_bridge/README.md; 0.9 and 0.10 do not interoperate),
# the pinned numpy and OpenCV (headless) wheels of the ArUco perception process
# (ipc_bridge/python/perception.py), the pinned MuJoCo wheel of the MuJoCo plant
# (ipc_bridge/python/mujoco_plant.py, `vcc sim-robot --backend mujoco`) and the pinned mcap
# reader that checks `vcc record`'s files (tests/mcap_record.rs).
#
#   bash ipc_bridge/python/setup_venv.sh [VENV_DIR]
#
# VENV_DIR defaults to $VCC_IOX2_VENV, else <repo>/target/iceoryx2-venv. Idempotent: an existing
# environment with the right version is reused without touching the network. Prints the path of
# the environment's python on the last line of standard output (everything else goes to
# standard error). Installs python3 and its venv module with apt-get if they are missing.
set -euo pipefail
VERSION=0.9.3
NUMPY=2.2.6
OPENCV=4.12.0.88
MCAP=1.6.0
MUJOCO=4.0.0
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
venv=${1:-${VCC_IOX2_VENV:-$repo/target/iceoryx2-venv}}
py=${PYTHON:-python3}

has_version() {
    [ -x "$venv/bin/python" ] && "$venv/bin/python" - "$VERSION" "$NUMPY" "$OPENCV" "$MCAP" "$MUJOCO" <<'PY' 2>/dev/null
import importlib.metadata as m, sys
want = {"iceoryx2": sys.argv[1], "numpy": sys.argv[2], "opencv-python-headless": sys.argv[3],
        "mcap": sys.argv[4], "mujoco": sys.argv[5]}
sys.exit(0 if all(m.version(k) == v for k, v in want.items()) else 1)
PY
}

if has_version; then
    echo "$venv/bin/python"
    exit 0
fi

if ! command -v "$py" >/dev/null 2>&1; then
    echo "setup_venv: $py not found; installing python3 with apt-get" >&2
    apt-get update >&2 && apt-get install -y python3 python3-venv >&2
fi
rm -rf "$venv"
mkdir -p "$(dirname "$venv")"
if ! "$py" -m venv "$venv" >&2; then
    echo "setup_venv: the venv module is missing; installing python3-venv with apt-get" >&2
    apt-get update >&2 && apt-get install -y python3-venv >&2
    rm -rf "$venv"
    "$py" -m venv "$venv" >&2
fi
"$venv/bin/python" -m pip install --disable-pip-version-check --no-input -q \
    "iceoryx2==$VERSION" "numpy==$NUMPY" "opencv-python-headless==$OPENCV" "mcap==$MCAP" \
    "mujoco==$MUJOCO" >&2
has_version || {
    echo "setup_venv: iceoryx2==$VERSION numpy==$NUMPY opencv-python-headless==$OPENCV mcap==$MCAP mujoco==$MUJOCO did not install" >&2
    exit 1
}
echo "$venv/bin/python"
