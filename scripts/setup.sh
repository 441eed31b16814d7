#!/usr/bin/env bash
# Sets up a fresh machine: Debian packages, the Python 3.11 venv, and the editable build of
# raycast_core. Idempotent: a second run only re-checks.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES="blender libllvm19 xvfb"
missing=""
for p in $APT_PACKAGES; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  echo "[setup] apt-get install$missing"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi

PY=${PYTHON:-python3.11}
if ! command -v "$PY" >/dev/null 2>&1; then
  echo "[setup] error: Python 3.11 is required (bpy 5.0.1 supports only 3.11); set PYTHON=..." >&2
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $PY"
  "$PY" -m venv .venv
fi
stamp=.venv/.requirements.sha
want=$(sha256sum requirements.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing requirements"
  .venv/bin/pip install -q --disable-pip-version-check -r requirements.txt 2>&1 | grep -v '^WARNING: Location' || true
  echo "[setup] building raycast_core (editable, C++ extension)"
  .venv/bin/pip install -q --disable-pip-version-check --no-build-isolation -e . 2>&1 | grep -v '^WARNING: Location' || true
  echo "$want" > "$stamp"
fi
.venv/bin/python -c "import raycast_core._core" || { echo "[setup] error: raycast_core._core does not import" >&2; exit 1; }
echo "[setup] ready"
