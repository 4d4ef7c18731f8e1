#!/usr/bin/env bash
# Creates (once) the Python virtual environment of the peer benchmarks and prints its python.
# The folder is $POSTURA_PEERS_VENV, default ~/.cache/postura/peers-venv.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${POSTURA_PEERS_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/postura/peers-venv}"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import casadi, daqp, numpy" 2>/dev/null; then
  python3 -m venv "$venv" >&2
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements.txt" >&2
fi
echo "$venv/bin/python"
