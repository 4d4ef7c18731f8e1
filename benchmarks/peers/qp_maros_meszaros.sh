#!/usr/bin/env bash
# postura-qp against DAQP on the Maros-Meszaros problems, same run: builds postura
# (release), creates the Python environment of setup_venv.sh if needed, prints the table of
# docs/qp-maros-meszaros.md. Usage: benchmarks/peers/qp_maros_meszaros.sh [SHARED_DIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
shared="${1:-${POSTURA_SHARED:-$repo/../shared}}"
cargo build --release -p postura --manifest-path "$repo/Cargo.toml"
py="$("$here/setup_venv.sh")"
"$py" "$here/qp_daqp.py" --postura "$repo/target/release/postura" \
    --dir "$shared/bench/qp/maros_meszaros" --json "$repo/target/qp_maros_meszaros.json"
