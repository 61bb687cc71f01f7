#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite: lint, pure core, ROS, colcon build.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
scripts/setup.sh
.venv/bin/ruff check ked_twin test bench scripts launch bags
.venv/bin/mypy ked_twin/model ked_twin/analysis   # mypy.ini: every body checked
if [ "$#" -gt 0 ]; then
  exec .venv/bin/python -m pytest -q --durations=15 "$@"
fi
# The whole suite as two pytest runs side by side, each on its own ROS domain: the nodes' tests
# mostly wait on DDS and the clock, the core's keep both cores busy (CI must stay under 20 min).
# The slowest tests of each are printed.
ros_log=$(mktemp)
# The shared recordings' analyses (5 minutes) run in the nodes' lane, after its tests, to even
# the two out.
# The 20 rpm analysis (mostly the plant's single-threaded warm-up, 1-2 minutes) runs there too.
slow20=test/analysis/test_close_loop.py::test_nominal_recording_at_20_rpm_names_nothing
ROS_DOMAIN_ID=$(( ROS_DOMAIN_ID + 1 )) .venv/bin/python -m pytest -q --durations=8 \
  test/nodes test/test_package.py "$slow20" test/analysis/test_shared_recordings.py \
  > "$ros_log" 2>&1 &
ros_pid=$!
trap 'kill "$ros_pid" 2>/dev/null || true' INT TERM
core_rc=0
.venv/bin/python -m pytest -q --durations=12 --ignore=test/nodes --ignore=test/test_package.py \
  --ignore=test/analysis/test_shared_recordings.py --deselect "$slow20" || core_rc=$?
ros_rc=0
wait "$ros_pid" || ros_rc=$?
echo "== the nodes' tests (test/nodes, test/test_package.py), the 20 rpm analysis and the shared recordings', run beside the core's:"
cat "$ros_log"
rm -f "$ros_log"
echo "== core: exit $core_rc; nodes: exit $ros_rc"
[ "$core_rc" -eq 0 ] && [ "$ros_rc" -eq 0 ]
