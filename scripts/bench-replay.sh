#!/usr/bin/env bash
# Replay throughput of reckon against pymavlink on the same tlog, side by side.
#   scripts/bench-replay.sh            (RECKON_PYTHON or .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${RECKON_PYTHON:-$PWD/.venv/bin/python}"
TLOG="$PWD/target/bench-replay.tlog"
mkdir -p target
echo "building and running reckon's replay benchmark (release)…" >&2
R=$(cargo bench --quiet --bench replay -- --simple "$TLOG" 2>/dev/null | tail -n 1)
echo "reckon:    $R"
P=$("$PY" tests/python/rec_bench_pymavlink.py dialects/reckon.xml "$TLOG" 3)
echo "pymavlink: $P"
"$PY" - "$R" "$P" <<'PYEOF'
import json, sys
r, p = json.loads(sys.argv[1]), json.loads(sys.argv[2])
if r["records"] != p["records"]:
    print("warning: record counts differ: reckon %d, pymavlink %d" % (r["records"], p["records"]))
print("records: %d (%.1f MB)" % (r["records"], r["bytes"] / 1e6))
print("reckon read:   %10.0f records/s  (%.1fx pymavlink)" % (r["read_records_per_s"], r["read_records_per_s"] / p["records_per_s"]))
print("reckon replay: %10.0f records/s  (%.1fx pymavlink parse only)" % (r["replay_records_per_s"], r["replay_records_per_s"] / p["records_per_s"]))
print("pymavlink:     %10.0f records/s" % p["records_per_s"])
PYEOF
