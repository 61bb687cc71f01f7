#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite: lint, pure core, ROS, colcon build.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
scripts/setup.sh
.venv/bin/ruff check ked_twin test bench scripts launch bags
.venv/bin/mypy ked_twin/model ked_twin/analysis   # mypy.ini: every body checked
.venv/bin/python -m pytest -q --durations=15 "$@"   # the slowest, to keep CI under 20 min
