#!/usr/bin/env bash
# Postures per second of `postura solve --batch` on N (default 1000) two-contact Talos
# problems with JOBS (default 2) threads, release build. Usage:
#   bash benchmarks/batch/run.sh            # N=1000 JOBS=2
#   N=200 JOBS=1 bash benchmarks/batch/run.sh
#   bash benchmarks/batch/run.sh --max-restoration-iterations 50 --restoration-stall 10 --no-retry   # fast settings
# Arguments are passed to `postura solve --batch` (settings overrides).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
N="${N:-1000}"
JOBS="${JOBS:-2}"
SHARED="${POSTURA_SHARED:-$repo/../shared}"
cd "$repo"
cargo build --release -p postura >&2
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp "$here/talos_two_feet.toml" "$work/"
python3 "$here/make_problems.py" --n "$N" --out "$work/problems.jsonl"
start=$(date +%s.%N)
status=0
target/release/postura solve --batch "$work/problems.jsonl" --out "$work/results.jsonl" \
    --jobs "$JOBS" --robots "$SHARED/robots" "$@" || status=$?
end=$(date +%s.%N)
python3 - "$work/results.jsonl" "$start" "$end" "$N" "$JOBS" <<'PY'
import json, statistics, sys
path, start, end, n, jobs = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
rows = [json.loads(l) for l in open(path)]
ok = [r for r in rows if r.get("status", "").startswith("converged") and r["verification"]["verified"]]
times = sorted(r["solve_time_s"] for r in ok)
wall = end - start
print(f"{len(rows)} problems, {jobs} threads: {wall:.2f} s wall (loading included), "
      f"{len(rows) / wall:.1f} postures/s; {len(ok)} converged and verified "
      f"({100 * len(ok) / max(1, len(rows)):.1f}%), median solve {1e3 * statistics.median(times):.2f} ms, "
      f"median iterations {statistics.median(r['iterations'] for r in ok):.0f}")
PY
exit $status
