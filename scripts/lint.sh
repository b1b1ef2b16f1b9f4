#!/usr/bin/env bash
# The habits that check themselves: ruff (rule set in pyproject.toml), mypy strict on the core
# (lbmstats/, settings in pyproject.toml's [tool.mypy]) and the import-linter contracts
# (layers policy -> sim -> core; the core never imports torch or mujoco).
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/ruff check lbmstats lbmstats_sim lbmstats_policy tests benchmarks scripts
PYTHONPATH=$PWD .venv/bin/lint-imports
.venv/bin/mypy
