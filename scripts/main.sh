#!/usr/bin/env bash
# The main job: (re)create .venv, then run the default scenario (Fig. 6-5) over ROS 2:
# bridge, servo and recorder as separate processes in lock-step on a private
# ROS_DOMAIN_ID with localhost discovery. Leaves runs/fig6_5/{bag/,metrics.json,*.png}.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/bootstrap.sh
. scripts/env.sh
out=runs/fig6_5
status=0
takegaki run fig6_5.yaml --out "$out" --transport ros || status=$?
if [ "$status" -le 1 ]; then
    echo "bag:     $PWD/$out/bag   (takegaki analyze $out/bag recomputes the metrics from it)"
    echo "metrics: $PWD/$out/metrics.json"
    echo "figures: $(ls -1 "$PWD/$out"/*.png | paste -sd' ')"
    echo "params:  $PWD/$out/params.yaml   (logs in $PWD/$out/logs/)"
fi
exit "$status"
