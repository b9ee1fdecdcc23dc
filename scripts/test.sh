#!/usr/bin/env bash
# The README's test command: installs what the tests need and runs every test,
# lint and the brief property/fuzz passes. Needs only the Rust toolchain and
# python3 on the machine; everything else it installs when missing:
#   * a Python venv (.venv) with pymavlink and GeographicLib
#     (tests/python/requirements.txt), for the interop tests;
#   * cargo-nextest (from source, `cargo install --locked`), the runner that
#     runs every test as its own process, so the real-time tests overlap;
#   * Debian's chromium, for the status page's browser test.
# Each stage prints its wall time; docs/figures.md#the-test-suite has the
# figures and how they were measured.
set -euo pipefail
cd "$(dirname "$0")/.."

SUITE_T0=$SECONDS
stage() {
    local name=$1 t0=$SECONDS
    shift
    "$@"
    printf 'stage %-8s %4d s\n' "$name" $((SECONDS - t0)) >&2
}

python_deps() {
    if [ ! -x .venv/bin/python ]; then
        python3 -m venv .venv
    fi
    .venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
    .venv/bin/python -c "import pymavlink, geographiclib"
}

chromium_dep() {
    if ! command -v chromium >/dev/null 2>&1 && [ -z "${RECKON_CHROMIUM:-}" ]; then
        echo "installing chromium (Debian package) for the status page's browser test" >&2
        local sudo=""
        [ "$(id -u)" -ne 0 ] && sudo="sudo"
        $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
        $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
    fi
}

clippy_dep() {
    if [ ! -x "$(rustc --print sysroot)/bin/clippy-driver" ] && command -v rustup >/dev/null 2>&1; then
        echo "installing the clippy component (rustup)" >&2
        rustup component add clippy
    fi
}

nextest_dep() {
    if ! cargo nextest --version >/dev/null 2>&1; then
        echo "installing cargo-nextest from source (once per machine)" >&2
        cargo install cargo-nextest --locked
    fi
}

deps() {
    python_deps
    chromium_dep
    clippy_dep
    nextest_dep
}

stage deps deps
export RECKON_PYTHON="$PWD/.venv/bin/python"

stage fmt cargo fmt --all -- --check
# Build every test target once (lib, bin, the integration binaries, benches
# and examples in test mode), then run them all through nextest: every test
# in its own process, up to eight at once (.config/nextest.toml).
#
# The build is the lint: this package's crates are compiled by clippy-driver
# (what `cargo clippy` runs, as RUSTC_WORKSPACE_WRAPPER) with `-D warnings`,
# so every target `cargo clippy --all-targets` checks is linted while it is
# compiled, and any lint fails the build; dependencies are compiled by rustc
# as usual. A separate `cargo clippy` pass would compile everything a second
# time (docs/figures.md#the-test-suite). Incremental compilation is off: a
# from-scratch build is ~20 % faster without it.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
export RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver"
export CLIPPY_ARGS="-Dwarnings"
stage build cargo nextest run --all-targets --locked --no-run
stage test cargo nextest run --all-targets --locked --profile "${RECKON_NEXTEST_PROFILE:-default}"
printf 'stage %-8s %4d s\n' total $((SECONDS - SUITE_T0)) >&2
