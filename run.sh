#!/usr/bin/env bash
# Set everything up (first run only) and run the main job: `quad fly` on the default mission
# (the default city, buildings missing from the planner's map found in flight), then its report.
# Extra arguments go to `quad fly` (e.g. ./run.sh --planner astar --composed).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$root/scripts/bootstrap.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/runs/log}"
run="$root/runs/fly-$(date +%Y%m%d-%H%M%S)"
status=0
"$root/.venv/bin/quad" fly --record "$run" "$@" || status=$?
if [ -d "$run" ]; then
    "$root/.venv/bin/quad" report "$run"
    echo "run.sh: the bag, fly.json and launch.log are in $run; plots and summary.md in $run/report"
fi
exit "$status"
