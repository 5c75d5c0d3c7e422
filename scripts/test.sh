#!/usr/bin/env bash
# Run the whole test suite (creates/refreshes .venv first). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/bootstrap.sh
. scripts/env.sh
exec python -m pytest -q "$@"
