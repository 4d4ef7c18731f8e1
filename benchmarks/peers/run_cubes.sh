#!/usr/bin/env bash
# Cube stacking: Postura (manifold formulation, default settings) and IPOPT (real-space
# formulation, exact Hessians) on the same instance files, in the same run, then the table.
#   benchmarks/peers/run_cubes.sh [N ...]        (default: 2 3 4 5 6 7; instances from $POSTURA_SHARED)
# Extra options for Postura go in POSTURA_BENCH_ARGS (e.g. "--no-regularize-bfgs").
# LIMIT=K keeps the first K instances of each file.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
shared="${POSTURA_SHARED:-$root/../shared}"
sizes=("$@"); [ ${#sizes[@]} -gt 0 ] || sizes=(2 3 4 5 6 7)
py="$("$root/benchmarks/peers/setup_venv.sh")"
cargo build --release -q -p postura --manifest-path "$root/Cargo.toml"
out="${OUT:-$root/target/peers}"; mkdir -p "$out"
: > "$out/cubes_postura.jsonl"; : > "$out/cubes_ipopt.jsonl"
limit=(); [ -n "${LIMIT:-}" ] && limit=(--limit "$LIMIT")
for n in "${sizes[@]}"; do
  f="$shared/bench/cubes/cubes_$n.json"
  # shellcheck disable=SC2086
  "$root/target/release/postura" bench cubes --instances "$f" --formulation manifold ${POSTURA_BENCH_ARGS:-} "${limit[@]}" >> "$out/cubes_postura.jsonl"
  "$py" "$root/benchmarks/peers/cubes_ipopt.py" "$f" "${limit[@]}" >> "$out/cubes_ipopt.jsonl"
done
"$py" "$root/benchmarks/peers/compare_cubes.py" "$out/cubes_postura.jsonl" "$out/cubes_ipopt.jsonl"
