#!/usr/bin/env bash
# Regenerate the README's gallery: run every config/scenarios/fig*.yaml in process (or
# reuse runs/gallery/<name>/ if it holds the run's series.npz), redraw its figures, write
# the ones the gallery shows into docs/gallery/ (dpi 80), the quoted metrics into
# docs/gallery/metrics.json and the README's gallery section from them.
#   ./scripts/gallery.sh                 # every fig scenario (reusing runs/gallery/)
#   ./scripts/gallery.sh fig7_6 fig7_8   # only these
#   ./scripts/gallery.sh --runs DIR      # run directories elsewhere
# Needs the venv (./scripts/test.sh or ./scripts/main.sh creates it). The in-process runs
# touch no DDS. All fig scenarios take about 10 CPU minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/env.sh
exec python -m takegaki_control.runners.gallery "$@"
