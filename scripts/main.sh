#!/usr/bin/env bash
# The main job: (re)create .venv, then run the default scenario.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/bootstrap.sh
. scripts/env.sh
takegaki model si_4dof.urdf --q 0 -0.3 1.5 0.37
takegaki model arm_6dof.urdf --q 0 0 0.436 0.785 0 0.82
