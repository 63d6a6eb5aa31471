#!/usr/bin/env bash
# Set up crystalbox on a fresh machine: a virtual environment with the package
# and its test dependencies, and a libLLVM >= 16 for Dr.Jit's LLVM backend.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=${VENV:-.venv}

have_llvm() {
  "$PY" - <<'PYEOF'
import sys
sys.path.insert(0, ".")
from crystalbox import _llvm
sys.exit(0 if _llvm.configure() else 1)
PYEOF
}

if ! have_llvm; then
  echo "setup: no libLLVM >= 16 found; installing Debian's libllvm19" >&2
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq && apt-get install -y -qq libllvm19 >/dev/null
  elif command -v sudo >/dev/null && command -v apt-get >/dev/null; then
    sudo apt-get update -qq && sudo apt-get install -y -qq libllvm19 >/dev/null
  else
    echo "setup: cannot install it here; install libLLVM >= 16 (e.g. 'apt-get install libllvm19')" \
         "or set DRJIT_LIBLLVM_PATH" >&2
    exit 1
  fi
fi

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null
"$VENV/bin/python" -m pip install -q -e ".[test]"
touch "$VENV/.installed"
echo "setup: ready ($("$VENV/bin/python" -c 'import crystalbox, os; print(os.environ.get("DRJIT_LIBLLVM_PATH"))'))"
