#!/usr/bin/env bash
# Set everything up (first run only) and run the main job.
# For now the main job is the demo graph: a traffic generator and a monitor, recorded to a bag.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$root/scripts/bootstrap.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/runs/log}"
bag="$root/runs/demo-$(date +%Y%m%d-%H%M%S)"
"$root/.venv/bin/quad" launch demo --record "$bag" --duration "${QUAD_DEMO_DURATION_S:-5}"
"$root/.venv/bin/quad" bag info "$bag"
echo "run.sh: the bag is in $bag"
