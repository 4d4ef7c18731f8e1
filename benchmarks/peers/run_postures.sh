#!/usr/bin/env bash
# The posture benchmark: Postura (the posture generator's default Hessian chain, one thread)
# and IPOPT (CasADi, exact Hessians) on the same problems and starting points, in the same run,
# then the table per (contacts, fraction).
#   benchmarks/peers/run_postures.sh talos|g1 [SEED]     (default seed 2026)
# PROBLEMS=K problems per number of contacts (default 10); FRACTIONS (default 1.0,0.6,0.2);
# CONTACTS (default 2,3,4).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
robot="${1:?robot: talos or g1}"; seed="${2:-2026}"
case "$robot" in
  talos) args=(--robot talos_data/robots/talos_reduced.urdf --srdf talos_data/srdf/talos.srdf) ;;
  g1) args=(--robot g1_description/urdf/g1_29dof_rev_1_0.urdf) ;;
  *) echo "unknown robot '$robot' (talos, g1)" >&2; exit 2 ;;
esac
export POSTURA_SHARED="${POSTURA_SHARED:-$root/../shared}"
py="$("$root/benchmarks/peers/setup_venv.sh")"
cargo build --release -q -p postura --manifest-path "$root/Cargo.toml"
bin="$root/target/release/postura"
out="${OUT:-$root/target/peers}"; mkdir -p "$out"
pre="$out/postures_${robot}_$seed"
"$bin" bench postures "${args[@]}" --contacts "${CONTACTS:-2,3,4}" --problems "${PROBLEMS:-10}" \
  --fractions "${FRACTIONS:-1.0,0.6,0.2}" --hessian "bfgs-self-scaled>bfgs-self-scaled@rho=1000" \
  --blend-half-sitting --seed "$seed" --threads 1 --json \
  --export "$pre.export.json" --records "$pre.postura.jsonl" > "$pre.postura.summary.jsonl"
"$py" "$root/benchmarks/peers/postures_ipopt.py" "$pre.export.json" --out "$pre.ipopt.raw.jsonl" 2> "$pre.ipopt.log"
"$bin" bench check-postures --export "$pre.export.json" --records "$pre.ipopt.raw.jsonl" \
  --out "$pre.ipopt.jsonl"
"$py" "$root/benchmarks/peers/compare_postures.py" "$pre.postura.jsonl" "$pre.ipopt.jsonl" --robot "$robot"
