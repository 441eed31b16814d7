#!/usr/bin/env bash
# The README's main job: set up (idempotent), render the bundled Whitted scene, and write its
# Mitsuba cross-check report to out/report/report.html.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export DRJIT_LIBLLVM_PATH=${DRJIT_LIBLLVM_PATH:-/usr/lib/x86_64-linux-gnu/libLLVM-19.so}
.venv/bin/python -m raycast_core --scene whitted --width 640 --height 480 --out out/whitted.png
.venv/bin/python -m validation --demo --out out/report
