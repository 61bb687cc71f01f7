#!/usr/bin/env bash
# The main job: set up (idempotent), run the twin's nodes, replay shipped recordings through the
# player into the comparator while the simulation runs, then close the loop on every bag.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
scripts/setup.sh
out="${OUT:-out}"
mkdir -p "$out"
logs=$(mktemp -d)
pids=()
cleanup() { for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT

echo "== nodes on ROS_DOMAIN_ID=$ROS_DOMAIN_ID (loopback only)"
.venv/bin/param_node > "$logs/params.log" 2>&1 & pids+=($!)
.venv/bin/sim_node > "$logs/sim.log" 2>&1 & pids+=($!)
.venv/bin/comparator_node > "$logs/comparator.log" 2>&1 & pids+=($!)
for bag in bags/nominal_160 bags/machine_b_300; do
  echo "== replaying $bag into ked_comparator (ked_sim runs beside it)"
  .venv/bin/bag_player "$bag" --wait-for-subscribers 20 > "$logs/player.log" 2>&1
  sleep 1.5
  grep -h "cycle " "$logs/comparator.log" | sed 's/^.*\] //' | tail -n +${seen:-1} || true
  seen=$(( $(grep -c "cycle " "$logs/comparator.log" || true) + 1 ))
done
grep -h "camshaft_speed_rpm\|flywheel" "$logs/sim.log" | tail -2 || true
cleanup
pids=()

echo
echo "== close_loop on every shipped recording (reports and figures in $out/)"
for bag in bags/*/; do
  name=$(basename "$bag")
  .venv/bin/close_loop "$bag" --json "$out/$name.json" 2>/dev/null
done
