#!/usr/bin/env bash
# Solves every example scenario (examples/*.toml) and draws its result into
# docs/render_<name>.png (the pictures of the README). Usage:
#   bash scripts/render_examples.sh [PROFILE]   # PROFILE: release (default) or debug
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
profile="${1:-release}"
robots="${POSTURA_SHARED:-$repo/../shared}/robots"
cd "$repo"
if [ "$profile" = release ]; then cargo build --release -p postura >&2; else cargo build -p postura >&2; fi
bin="target/$profile/postura"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# One robots root for the renderer: the shared robots and the example robot files
# (examples/robots, which the scenarios name robots/...).
mkdir -p "$work/robots"
if [ -d "$robots" ]; then ln -s "$robots"/* "$work/robots/"; fi
ln -sfn "$repo/examples/robots" "$work/robots/robots"
for f in examples/*.toml; do
    name="$(basename "$f" .toml)"
    # The infeasible example fails on purpose (exit 1): its best point is drawn.
    "$bin" solve "$f" --robots "$robots" --out "$work/$name.json" > /dev/null || true
    # Robots are looked up in the shared data, then beside the examples (examples/robots).
    "$bin" render "$work/$name.json" --robots "$work/robots" --png "docs/render_$name.png" 2>/dev/null \
        || "$bin" render "$work/$name.json" --robots examples --png "docs/render_$name.png"
done
