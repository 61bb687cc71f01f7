#!/usr/bin/env bash
# Set up (idempotent) and run the test suite but its release tier (lint, pure core, ROS, colcon
# build); `scripts/test.sh --release` runs that tier, arguments a pytest selection.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
scripts/setup.sh
.venv/bin/ruff check ked_twin test bench scripts launch bags
if [ "$#" -gt 0 ]; then
  .venv/bin/mypy ked_twin/model ked_twin/analysis   # mypy.ini: every body checked
fi
if [ "${1:-}" = "--release" ]; then
  # the release tier (pytest.ini's `release` marker): minutes-long analyses whose cases quicker
  # tests cover in CI; run before each release, beside CI
  shift
  exec .venv/bin/python -m pytest -q --durations=10 -m release "$@"
fi
if [ "$#" -gt 0 ]; then
  exec .venv/bin/python -m pytest -q --durations=15 "$@"
fi
# The suite without the release tier, as two pytest runs side by side, each on its own ROS
# domain: the nodes' tests mostly wait on DDS and the clock, so their lane also takes the
# selection's, the fleet's and the shared recordings' analyses; the core's keeps both cores busy.
# CI must stay under 20 min. The slowest tests of each are printed.
# mypy (mypy.ini: every body checked) runs beside them too.
ros_log=$(mktemp)
mypy_log=$(mktemp)
.venv/bin/mypy ked_twin/model ked_twin/analysis > "$mypy_log" 2>&1 &
mypy_pid=$!
NODES_LANE=(test/nodes test/test_package.py test/analysis/test_selection.py test/test_fleet.py
            test/analysis/test_shared_recordings.py)
ROS_DOMAIN_ID=$(( ROS_DOMAIN_ID + 1 )) .venv/bin/python -m pytest -q --durations=8 -m "not release" \
  "${NODES_LANE[@]}" > "$ros_log" 2>&1 &
ros_pid=$!
trap 'kill "$ros_pid" "$mypy_pid" 2>/dev/null || true' INT TERM
core_rc=0
.venv/bin/python -m pytest -q --durations=12 -m "not release" \
  "${NODES_LANE[@]/#/--ignore=}" || core_rc=$?
ros_rc=0
wait "$ros_pid" || ros_rc=$?
mypy_rc=0
wait "$mypy_pid" || mypy_rc=$?
echo "== the nodes' tests (test/nodes, test/test_package.py), the selection's, the fleet's and the shared recordings', run beside the core's:"
cat "$ros_log"
echo "== mypy:"
cat "$mypy_log"
rm -f "$ros_log" "$mypy_log"
echo "== core: exit $core_rc; nodes: exit $ros_rc; mypy: exit $mypy_rc"
[ "$core_rc" -eq 0 ] && [ "$ros_rc" -eq 0 ] && [ "$mypy_rc" -eq 0 ]
