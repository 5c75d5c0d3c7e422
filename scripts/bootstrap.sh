#!/usr/bin/env bash
# Create or refresh the project's virtual environment (.venv) and install the
# package into it. Needs only Python 3.11 with pip and venv; everything else
# comes pinned from PyPI (requirements*.txt).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv
python=${PYTHON:-$(command -v python3.11 || command -v python3)}
if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
    echo "bootstrap: need Python 3.11 (the ROS 2 Jazzy wheels are cp311); got $("$python" -V)" >&2
    exit 2
fi
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
stamp="$venv/.requirements.sha256"
want=$(cat requirements.txt requirements-test.txt | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip==24.3.1
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
        -r requirements.txt -r requirements-test.txt
    echo "$want" > "$stamp"
fi
rm -rf build ./*.egg-info
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    --no-build-isolation --force-reinstall . > /dev/null
rm -rf build ./*.egg-info
