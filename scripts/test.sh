#!/usr/bin/env bash
# The README's test command: installs what the tests need (a Python venv with
# pymavlink and GeographicLib from tests/python/requirements.txt) and runs
# every test, lint and the brief property/fuzz passes. Needs only the Rust
# toolchain and python3 on the machine.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
export RECKON_PYTHON="$PWD/.venv/bin/python"
"$RECKON_PYTHON" -c "import pymavlink, geographiclib; print('python deps: pymavlink', pymavlink.__version__ if hasattr(pymavlink, '__version__') else 'ok')"

cargo fmt --all -- --check
cargo clippy --all-targets --locked -- -D warnings
cargo test --all-targets --locked
