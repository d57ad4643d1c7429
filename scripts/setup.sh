#!/usr/bin/env bash
# Fresh-machine setup: a virtual environment in .venv with ejax (editable), its test tools and the
# test-only reference simulator. Idempotent: re-running only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
"$PY" -c 'import sys; assert sys.version_info >= (3, 11), "ejax needs Python >= 3.11"'
[ -x .venv/bin/python ] || "$PY" -m venv .venv
PIP=".venv/bin/python -m pip --disable-pip-version-check -q"
EXTRAS="dev"
if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then EXTRAS="dev,cuda"; fi
$PIP install -e ".[${EXTRAS}]"
# Reference PushT (gym-pusht) for parity tests only. --no-deps: its opencv-python requirement would
# overwrite opencv-python-headless's cv2 (see ../shared/specs/dependencies.md).
$PIP install --no-deps gym-pusht==0.1.8
$PIP install 'pymunk>=6.6,<7' 'pygame>=2.5.2,<2.7' 'shapely>=2,<3'
echo "ejax is set up in .venv (extras: ${EXTRAS})"
