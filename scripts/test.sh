#!/usr/bin/env bash
# The README's test command: installs what the tests need (a Python venv with
# pymavlink and GeographicLib from tests/python/requirements.txt) and runs
# every test, lint and the brief property/fuzz passes. Needs only the Rust
# toolchain and python3 on the machine (and installs Debian's chromium when
# missing, for the status page's browser test).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
export RECKON_PYTHON="$PWD/.venv/bin/python"
"$RECKON_PYTHON" -c "import pymavlink, geographiclib; print('python deps: pymavlink', pymavlink.__version__ if hasattr(pymavlink, '__version__') else 'ok')"

# The status page's browser test (tests/web.rs) runs Debian's headless Chromium.
if ! command -v chromium >/dev/null 2>&1 && [ -z "${RECKON_CHROMIUM:-}" ]; then
    echo "installing chromium (Debian package) for the status page's browser test"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi

cargo fmt --all -- --check
cargo clippy --all-targets --locked -- -D warnings
cargo test --all-targets --locked
