#!/usr/bin/env bash
# Before/after of the 24 h dive soak (issue 25) in one run: builds
# examples/soak_dive.rs against BASE_REV (default: the commit before the
# bounded dive collector) and against the working tree, runs both one after
# the other and prints their peak RSS side by side.
#
#   scripts/soak_dive.sh [BASE_REV] [HOURS]
#
# The base is exported with `git archive` into a temporary directory (no
# worktree), with this tree's examples/soak_dive.rs copied in, and built in
# target/soak-base/ (its own target directory: two copies of one package
# sharing a target directory can reuse each other's stale artifacts).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
base_rev="${1:-f9bbfbf}"
hours="${2:-24}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
git -C "$here" archive "$base_rev" | tar -x -C "$tmp"
cp "$here/examples/soak_dive.rs" "$tmp/examples/soak_dive.rs"
(cd "$tmp" && CARGO_TARGET_DIR="$here/target/soak-base" cargo build --release --example soak_dive --quiet)
cp "$here/target/soak-base/release/examples/soak_dive" "$tmp/soak_dive_base"
(cd "$here" && cargo build --release --example soak_dive --quiet)
cp "$here/target/release/examples/soak_dive" "$tmp/soak_dive_after"
echo "== before ($base_rev)"
"$tmp/soak_dive_base" "$hours" | tee "$tmp/before.txt"
echo "== after (working tree $(git -C "$here" rev-parse --short HEAD))"
"$tmp/soak_dive_after" "$hours" | tee "$tmp/after.txt"
b="$(grep '^SOAK_DIVE' "$tmp/before.txt")"
a="$(grep '^SOAK_DIVE' "$tmp/after.txt")"
kb() { sed -n "s/.*$1=\([0-9]*\).*/\1/p" <<<"$2"; }
echo "== ${hours} h dive, peak RSS at the end of the dive: before $(kb hwm_dive_kb "$b") kB, after $(kb hwm_dive_kb "$a") kB; with the record in hand: before $(kb hwm_end_kb "$b") kB, after $(kb hwm_end_kb "$a") kB"
echo "== smoothing the closed dive: peak RSS before $(kb hwm_smooth_kb "$b") kB, after $(kb hwm_smooth_kb "$a") kB; CPU before $(sed -n 's/.*smooth_cpu_s=\([0-9.]*\).*/\1/p' <<<"$b") s, after $(sed -n 's/.*smooth_cpu_s=\([0-9.]*\).*/\1/p' <<<"$a") s"
