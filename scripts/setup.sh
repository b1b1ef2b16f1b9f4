#!/usr/bin/env bash
# Create .venv with everything the tests need: the core, the sim and policy extras, dev tools.
# torch is pinned to the 2.13.0 CPU build first; a looser pin would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
# --no-compile: pip would byte-compile every installed .py file (about 340 MB of source, some 90 CPU
# seconds, most of it never imported); Python compiles the modules the tools and tests import when
# they first import them (and caches them in __pycache__ as usual). Measured on `pip install --no-deps
# transformers` alone: 18.5 -> 2.8 CPU s.
.venv/bin/python -m pip install -q --no-compile --upgrade pip
.venv/bin/python -m pip install -q --no-compile torch==2.13.0
.venv/bin/python -m pip install -q --no-compile -e '.[sim,policy,ray,dev]'
# headless Chromium renders the offline HTML plots in one test (skipped when it cannot be installed)
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
    || echo "setup: chromium could not be installed; the browser test will be skipped" >&2
fi
