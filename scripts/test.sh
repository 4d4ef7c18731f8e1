#!/usr/bin/env bash
# The project's test command (README "Tests"; .ci/run calls exactly this).
# Debug-build tests of the whole workspace, plus format and lint gates.
# Shared data (robots, reference, benchmark instances) is found through POSTURA_SHARED
# (default ../shared next to the repository); tests that need it skip with a notice.
set -euo pipefail
cd "$(dirname "$0")/.."

# Optional: a Python virtual environment with Pyomo for the AMPL .nl end-to-end test.
# Skipped (with a notice from the test) when Python or the package index is unavailable.
if [ -z "${POSTURA_PYTHON:-}" ]; then
  venv="${POSTURA_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/postura/pyomo-venv}"
  if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import pyomo" 2>/dev/null; then
    if command -v python3 >/dev/null 2>&1; then
      (python3 -m venv "$venv" && timeout 300 "$venv/bin/pip" install --quiet --disable-pip-version-check "pyomo>=6.7") \
        || echo "notice: could not set up Pyomo; the .nl end-to-end test will be skipped"
    fi
  fi
  if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import pyomo" 2>/dev/null; then
    export POSTURA_PYTHON="$venv/bin/python"
  fi
fi

# Optional: a Python virtual environment with MuJoCo and the packages that ship MJCF
# humanoids (gymnasium; dm_control's files only, without its dependencies) for the MJCF
# comparison test (crates/postura-robot/tests/mujoco.rs), skipped with a notice by the
# test when Python or the package index is unavailable.
if [ -z "${POSTURA_MUJOCO_PYTHON:-}" ]; then
  mj_venv="${POSTURA_MUJOCO_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/postura/mujoco-venv}"
  mj_ok() { "$mj_venv/bin/python" -c "import mujoco, gymnasium, importlib.util as u; assert u.find_spec('dm_control')" 2>/dev/null; }
  if [ ! -x "$mj_venv/bin/python" ] || ! mj_ok; then
    if command -v python3 >/dev/null 2>&1; then
      (python3 -m venv "$mj_venv" \
        && timeout 600 "$mj_venv/bin/pip" install --quiet --disable-pip-version-check mujoco gymnasium \
        && timeout 600 "$mj_venv/bin/pip" install --quiet --disable-pip-version-check --no-deps dm_control) \
        || echo "notice: could not set up MuJoCo; the MJCF comparison test will be skipped"
    fi
  fi
  if [ -x "$mj_venv/bin/python" ] && mj_ok; then
    export POSTURA_MUJOCO_PYTHON="$mj_venv/bin/python"
  fi
fi

cargo fmt --all -- --check
cargo clippy --workspace --all-targets --quiet -- -D warnings
cargo test --workspace

# A short coverage-guided fuzzing run of every reader (docs/fuzzing.md) when the fuzzer
# is available: its targets already built (scripts/fuzz.sh build), or POSTURA_FUZZ_SECONDS
# set (which builds them: several minutes, hence not by default on a fresh clone).
# POSTURA_FUZZ_SECONDS=0 skips it.
fuzz_bin="fuzz/target/$(rustc -vV | sed -n 's/^host: //p')/release/urdf"
fuzz_seconds="${POSTURA_FUZZ_SECONDS:-}"
if [ "$fuzz_seconds" = "0" ]; then
  echo "notice: fuzzing skipped (POSTURA_FUZZ_SECONDS=0)"
elif ! command -v c++ >/dev/null 2>&1; then
  echo "notice: fuzzing skipped (no C++ compiler for libFuzzer)"
elif [ -n "$fuzz_seconds" ] || [ -x "$fuzz_bin" ]; then
  bash scripts/fuzz.sh smoke "${fuzz_seconds:-20}"
else
  echo "notice: fuzzing skipped (targets not built: scripts/fuzz.sh build, or set POSTURA_FUZZ_SECONDS)"
fi

# The Python package (python/tests, docs/python.md): a cached virtual environment with
# maturin, pytest, numpy, Pinocchio (`pin`) and Ray (and the viewer's packages below); the package built from this
# repository in the debug profile (it reuses the workspace build above) and its tests.
# Skipped with a notice when Python or the package index is unavailable.
python_venv="${POSTURA_PY_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/postura/python-venv}"
python_pkgs=("maturin>=1.9.4,<2" pytest numpy pin ray)
if ! command -v python3 >/dev/null 2>&1; then
  echo "notice: python3 not found; the Python package tests are skipped"
else
  if ! "$python_venv/bin/python" -c "import maturin, pytest, numpy, pinocchio, ray" 2>/dev/null; then
    (python3 -m venv "$python_venv" \
      && timeout 900 "$python_venv/bin/pip" install --quiet --disable-pip-version-check "${python_pkgs[@]}") \
      || echo "notice: could not set up the Python test environment (package index unreachable?)"
  fi
  if "$python_venv/bin/python" -c "import maturin, pytest, numpy, pinocchio, ray" 2>/dev/null; then
    # Optional: the viewer's packages (postura[viewer]: viser, trimesh) and, for its
    # browser test, playwright's Python package driving Debian's chromium (playwright's
    # own browser download is not used). python/tests/test_viewer.py skips with a notice
    # when they are missing.
    if ! "$python_venv/bin/python" -c "import viser, trimesh, playwright" 2>/dev/null; then
      timeout 600 "$python_venv/bin/pip" install --quiet --disable-pip-version-check viser trimesh playwright \
        || echo "notice: could not install viser, trimesh and playwright; the viewer tests will be skipped"
    fi
    if [ ! -x /usr/bin/chromium ]; then
      if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        (export DEBIAN_FRONTEND=noninteractive
         timeout 900 apt-get install -y -qq chromium >/dev/null 2>&1 \
           || { timeout 300 apt-get update -qq && timeout 900 apt-get install -y -qq chromium >/dev/null; }) \
          || echo "notice: could not install chromium; the viewer's browser test will be skipped"
      else
        echo "notice: /usr/bin/chromium is missing (apt-get install chromium); the viewer's browser test will be skipped"
      fi
    fi
    cargo build -p postura --quiet
    PATH="$python_venv/bin:$PATH" MATURIN_PEP517_ARGS="--profile dev" "$python_venv/bin/pip" install --quiet --disable-pip-version-check \
      --no-build-isolation --no-deps --force-reinstall .
    rc=0
    POSTURA_BIN="$PWD/target/debug/postura" "$python_venv/bin/python" -m pytest python/tests -q -p no:cacheprovider || rc=$?
    if [ "$rc" -eq 5 ]; then
      echo "notice: pytest collected no Python tests"
    elif [ "$rc" -ne 0 ]; then
      exit "$rc"
    fi
  else
    echo "notice: the Python package tests are skipped (no test environment)"
  fi
fi
