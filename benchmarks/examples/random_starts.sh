#!/usr/bin/env bash
# Success and median solve time of example scenarios from 50 random starts each: the
# scenario's start with every joint moved by a uniform draw in [-P, P] (seeds 1..50),
# solved by `postura solve --batch` (release build, one thread). Usage:
#   bash benchmarks/examples/random_starts.sh [EXAMPLE.toml ...]
#   N=50 P=0.3 bash benchmarks/examples/random_starts.sh examples/humanoid_push.toml
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
N="${N:-50}"
P="${P:-0.3}"
SHARED="${POSTURA_SHARED:-$repo/../shared}"
cd "$repo"
cargo build --release -p postura >&2
examples=("$@")
[ ${#examples[@]} -gt 0 ] || examples=(examples/humanoid_push.toml examples/talos_table.toml)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "| example | starts | perturbation (rad or m) | converged and verified | median solve (ms) | the others |"
echo "| --- | --- | --- | --- | --- | --- |"
for ex in "${examples[@]}"; do
    name="$(basename "$ex" .toml)"
    python3 - "$repo/$ex" "$N" "$P" > "$work/$name.jsonl" <<'PY'
import json, sys
path, n, p = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
for seed in range(1, n + 1):
    print(json.dumps({"id": seed, "scenario": path, "seed": seed, "perturbation": p}))
PY
    target/release/postura solve --batch "$work/$name.jsonl" --out "$work/$name.out.jsonl" \
        --jobs 1 --robots "$SHARED/robots" > /dev/null 2>&1 || true
    python3 - "$work/$name.out.jsonl" "$ex" "$N" "$P" <<'PY'
import collections, json, statistics, sys
path, ex, n, p = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
rows = [json.loads(l) for l in open(path)]
ok = [r for r in rows if str(r.get("status", "")).startswith("converged")
      and r.get("verification", {}).get("verified")]
t = statistics.median(r["solve_time_s"] for r in ok) * 1e3 if ok else float("nan")
others = collections.Counter(
    "not verified" if str(r.get("status", "")).startswith("converged") else r.get("status")
    for r in rows if r not in ok)
rest = ", ".join(f"{k} {v}" for k, v in sorted(others.items())) or "none"
print(f"| `{ex}` | {n} | {p} | {len(ok)} / {len(rows)} | {t:.1f} | {rest} |")
PY
done
