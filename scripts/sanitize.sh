#!/usr/bin/env bash
# sanitize.sh - build raycast_core._core with AddressSanitizer + UndefinedBehaviorSanitizer
# (-DRAYCAST_SANITIZE=ON) into build/sanitize and run the core tests against that build.
#
# The sanitized module is made importable ahead of the editable install: a temp dir holds a
# raycast_core package of symlinks to the .py sources plus the sanitized _core .so, it goes first
# on PYTHONPATH, and the scikit-build editable finder is told to step aside (SKBUILD_EDITABLE_SKIP
# names its build dir). The script checks that raycast_core._core.__file__ is the sanitized one.
# Exit status: non-zero on a build failure, a test failure or any sanitizer report (ASan aborts on
# its first error; UBSan halts on error; the log is also scanned for reports).
# Usage: scripts/sanitize.sh [extra pytest args]      (about 3-5 minutes on 2 cores)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
BUILD=$ROOT/build/sanitize
cd "$ROOT"

cmake -S "$ROOT" -B "$BUILD" -DRAYCAST_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DPython_EXECUTABLE="$PY" -Dnanobind_DIR="$("$PY" -m nanobind --cmake_dir)" >/dev/null
cmake --build "$BUILD" -j "$(nproc)"
SO=$(find "$BUILD" -maxdepth 3 -name '_core*.so' -newer "$BUILD/CMakeCache.txt" -print -quit)
[ -n "$SO" ] || SO=$(find "$BUILD" -maxdepth 3 -name '_core*.so' -print -quit)
[ -n "$SO" ] || { echo "sanitize.sh: no _core*.so in $BUILD" >&2; exit 2; }

PKG=$(mktemp -d /tmp/raycast_sanitize.XXXXXX)
trap 'rm -rf "$PKG"' EXIT
mkdir -p "$PKG/raycast_core"
for f in "$ROOT"/raycast_core/*.py; do ln -s "$f" "$PKG/raycast_core/"; done
ln -s "$ROOT/raycast_core/reference" "$PKG/raycast_core/reference"
cp "$SO" "$PKG/raycast_core/"

SKIP=$("$PY" -c "import sys; print(':'.join(str(getattr(f, 'path', '') or '') for f in sys.meta_path if 'ScikitBuild' in type(f).__name__))")
export SKBUILD_EDITABLE_SKIP="$SKIP"
export PYTHONPATH="$PKG${PYTHONPATH:+:$PYTHONPATH}"
export LD_PRELOAD="$(gcc -print-file-name=libasan.so):$(gcc -print-file-name=libubsan.so)"
# Reports go to files as well: pytest's fd capture swallows a dying process's stderr.
REPORTS=$BUILD/sanitizer-reports
rm -rf "$REPORTS"; mkdir -p "$REPORTS"
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:halt_on_error=1:log_path=$REPORTS/asan
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1:log_path=$REPORTS/ubsan
export PYTHONMALLOC=malloc   # let ASan see Python-side buffers too
# -P: do not put the cwd (the source tree, whose raycast_core has no _core) first on sys.path.

got=$("$PY" -P -c "import raycast_core._core as c; print(c.__file__)")
case "$got" in
    "$PKG"/*) echo "sanitize.sh: using $got" ;;
    *) echo "sanitize.sh: raycast_core._core is $got, not the sanitized build" >&2; exit 3 ;;
esac

LOG="$BUILD/pytest.log"
set +e
"$PY" -P -m pytest -q -p no:cacheprovider tests/test_cpp_*.py tests/test_robustness_*.py tests/test_fuzz_*.py "$@" 2>&1 | tee "$LOG"
rc=${PIPESTATUS[0]}
set -e
if grep -qE "runtime error:|ERROR: AddressSanitizer|ERROR: LeakSanitizer|SUMMARY: UndefinedBehaviorSanitizer" "$LOG" \
   || [ -n "$(ls -A "$REPORTS" 2>/dev/null)" ]; then
    cat "$REPORTS"/* 2>/dev/null | head -60 >&2
    echo "sanitize.sh: sanitizer report found (see $LOG and $REPORTS)" >&2
    exit 1
fi
exit "$rc"
