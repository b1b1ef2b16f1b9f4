#!/usr/bin/env bash
# Run the whole test suite (the slow end-to-end tests included). Quick set: scripts/test.sh -m "not slow"
# The tests run on ${PYTEST_WORKERS:-2} processes (pytest-xdist --dist loadgroup: the tests marked
# xdist_group("name") share one worker; --no-loadscope-reorder: tests start in the order that
# tests/conftest.py sets, heaviest first). Pass -n N to choose, or PYTEST_WORKERS=0 for one process
# (what --pdb and -p no:xdist imply).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONHASHSEED=0
export LBMSTATS_CACHE_DIR=${LBMSTATS_CACHE_DIR:-$PWD/.cache/lbmstats}
workers=${PYTEST_WORKERS:-2}
for a in "$@"; do
  case $a in
    -n|-n[0-9]*|-nauto|-nlogical|--numprocesses|--numprocesses=*|--pdb|--trace|no:xdist|-pno:xdist) workers= ;;
  esac
done
if [ -n "$workers" ] && [ "$workers" != 0 ]; then
  set -- -n "$workers" --dist loadgroup --no-loadscope-reorder "$@"
fi
exec .venv/bin/python -m pytest "$@"
