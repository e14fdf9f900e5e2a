#!/usr/bin/env bash
# Reproduce the sample recording bags/paper_fst_22ms/ (+ paper_fst_22ms.rrd): one passage of the
# paper_fst train at 22 m/s (3.82 s of simulation), live from sim_node, profiles at 20 Hz.
#   bash bags/record_sample.sh          (from the repository, with the venv's scripts on PATH or in .venv/bin)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="${VENV_BIN:-$here/../.venv/bin}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-77}"
export ROS_LOG_DIR="$(mktemp -d)"
cd "$here"
rm -rf paper_fst_22ms paper_fst_22ms.rrd
# The recorder first, so it is subscribed when the simulator's topics appear and t = 0 is in the bag.
"$bin/recorder_node" -o paper_fst_22ms --rrd paper_fst_22ms.rrd --duration 3.85 &
recorder=$!
"$bin/sim_node" --ros-args -p preset:=paper_fst -p speed:=22.0 -p publish_rate:=20.0 &
sim=$!
trap 'kill -INT $sim $recorder 2>/dev/null || true; rm -rf "$ROS_LOG_DIR"' EXIT
wait $recorder
"$bin/fst-replay" paper_fst_22ms --rrd "$ROS_LOG_DIR/check.rrd" --no-progress
du -sh paper_fst_22ms paper_fst_22ms.rrd
