#!/usr/bin/env bash
# Creates (or refreshes) the project's virtual environment .venv/ with CPython 3.10, the `lava`,
# `cluster` (Ray, for `--cluster`) and `dev` extras and the pinned versions in constraints.txt.
# lava-nc 0.10 / lava-dl 0.6 import only on CPython 3.10 (the core without Lava, on 3.12 or later: scripts/setup_env_core.sh).
# Idempotent: a stamp of constraints.txt + pyproject.toml skips the install when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/setup_common.sh

if [ -x .venv/bin/python ] && ! .venv/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 10)' 2>/dev/null; then
  echo "error: .venv/ is not CPython 3.10 (lava-nc 0.10 needs python3.10); remove .venv/ and rerun" >&2
  exit 1
fi

stamp=".venv/.snn-deploy-stamp"
want=$(cat constraints.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

ensure_libusb

if [ ! -x .venv/bin/python ]; then
  py=$(find_python 3.10) || {
    echo "error: python3.10 not found. lava-nc 0.10.0 and lava-dl 0.6.0 need CPython 3.10;" \
         "install python3.10 or set PYTHON310=/path/to/python3.10" >&2; exit 1; }
  echo "[setup] creating .venv with $py"
  "$py" -m venv .venv
fi

echo "[setup] installing pinned dependencies (first time: a few minutes, ~6 GB)"
pip_install .venv constraints.txt dev,lava,cluster
# unittest2 (a lava-dl dependency) drags in the argparse backport, which shadows the standard
# library and breaks pytest: remove it.
.venv/bin/python -m pip uninstall -y -q argparse >/dev/null 2>&1 || true
.venv/bin/python -m pip show argparse >/dev/null 2>&1 && { echo "error: argparse backport still installed" >&2; exit 1; }
echo "$want" > "$stamp"
echo "[setup] .venv ready"
