#!/usr/bin/env bash
# Coverage-guided fuzzing of every reader with libFuzzer (libfuzzer-sys), on stable Rust:
# the coverage instrumentation is rustc's stable `-Cpasses=sancov-module`.
#   scripts/fuzz.sh build                 build every target
#   scripts/fuzz.sh run TARGET SECONDS    fuzz one target (corpus fuzz/corpus/TARGET,
#                                         seeded from the fixtures by `seed`)
#   scripts/fuzz.sh seed                  (re)copy the fixtures into the seed corpora
#   scripts/fuzz.sh smoke SECONDS         every target for SECONDS each (scripts/test.sh)
#   scripts/fuzz.sh targets               list the targets
# Crash inputs land in fuzz/artifacts/TARGET/. See docs/fuzzing.md.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

TARGETS="urdf srdf stl nl posture_json wrench_json scenario mjcf collada"
TRIPLE="$(rustc -vV | sed -n 's/^host: //p')"
export CARGO_TARGET_DIR="${POSTURA_FUZZ_TARGET_DIR:-$PWD/target}"
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares -Cllvm-args=-sanitizer-coverage-stack-depth \
--cfg fuzzing -Cdebug-assertions -Coverflow-checks"

build() {
  cargo build --release --quiet --target "$TRIPLE" --bins
}

seed() {
  local shared="${POSTURA_SHARED:-../../shared}"
  mkdir -p corpus
  for t in $TARGETS; do mkdir -p "corpus/$t"; done
  cp seeds/urdf/* corpus/urdf/ 2>/dev/null || true
  cp seeds/srdf/* corpus/srdf/ 2>/dev/null || true
  cp seeds/stl/* corpus/stl/ 2>/dev/null || true
  cp seeds/posture_json/* corpus/posture_json/ 2>/dev/null || true
  cp seeds/wrench_json/* corpus/wrench_json/ 2>/dev/null || true
  cp ../crates/postura-nl/tests/fixtures/*.nl corpus/nl/
  cp ../examples/*.toml ../crates/postura-posture/src/default_scenario.toml corpus/scenario/
  cp ../examples/robots/*.xml corpus/mjcf/
  if [ -d "$shared/robots" ]; then
    find "$shared/robots" -name '*.urdf' -size -40k -exec cp {} corpus/urdf/ \;
    find "$shared/robots" -name '*.srdf' -size -200k -exec cp {} corpus/srdf/ \;
    find "$shared/robots" -iname '*.stl' -size -40k | head -n 20 | xargs -r -I{} cp {} corpus/stl/
    find "$shared/robots" -iname '*.dae' -size -60k | head -n 20 | xargs -r -I{} cp {} corpus/collada/
  fi
}

run() {
  local t="$1" secs="$2"
  shift 2
  [ -d "corpus/$t" ] || seed
  mkdir -p "artifacts/$t"
  "$CARGO_TARGET_DIR/$TRIPLE/release/$t" "corpus/$t" \
    -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -timeout=10 \
    -artifact_prefix="artifacts/$t/" -print_final_stats=1 "$@"
}

case "${1:-}" in
  build) build ;;
  seed) seed ;;
  targets) echo "$TARGETS" ;;
  run) build; run "$2" "$3" "${@:4}" ;;
  smoke)
    # Short runs on a scratch copy of the corpus; a crash fails the run.
    build
    [ -d corpus ] || seed
    for t in $TARGETS; do
      [ -d "corpus/$t" ] || seed
      if ! run "$t" "${2:-20}" > "target/smoke-$t.log" 2>&1; then
        tail -n 30 "target/smoke-$t.log"
        echo "fuzz target $t failed: see fuzz/artifacts/$t/"
        exit 1
      fi
      echo "fuzz $t: $(grep -a -o 'stat::number_of_executed_units: [0-9]*' "target/smoke-$t.log" | tail -n 1)"
    done
    ;;
  *) sed -n '2,12p' "$0"; exit 2 ;;
esac
