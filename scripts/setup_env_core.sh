#!/usr/bin/env bash
# Creates (or refreshes) .venv-core312/ (or .venv-core313/ for `setup_env_core.sh 3.13`): the core
# of snn-deploy without Lava, with the `dev` extra and the pins of constraints-py312.txt
# (constraints-py313.txt), on that CPython ($PYTHON312 / $PYTHON313 name the interpreter).
# Idempotent: a stamp of the constraints + pyproject.toml skips the install when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/setup_common.sh

version=${1:-3.12}
tag=${version//./}
venv=".venv-core$tag"
pins="constraints-py$tag.txt"
[ -f "$pins" ] || { echo "error: no $pins: CPython $version has no pinned core environment" >&2; exit 1; }

if [ -x "$venv/bin/python" ] && ! "$venv/bin/python" -c "import sys; assert '%d.%d' % sys.version_info[:2] == '$version'" 2>/dev/null; then
  echo "error: $venv/ is not CPython $version; remove $venv/ and rerun" >&2
  exit 1
fi

stamp="$venv/.snn-deploy-stamp"
want=$(cat "$pins" pyproject.toml | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

ensure_libusb

if [ ! -x "$venv/bin/python" ]; then
  py=$(find_python "$version") || {
    echo "error: python$version not found; install it or set PYTHON$tag=/path/to/python$version" >&2
    exit 1; }
  echo "[setup] creating $venv with $py"
  "$py" -m venv "$venv"
fi

echo "[setup] installing the core with pinned dependencies into $venv (first time: a few minutes)"
pip_install "$venv" "$pins" dev
"$venv/bin/python" -c 'import importlib.util as u, sys; sys.exit(u.find_spec("lava") is not None)' \
  || { echo "error: $venv has Lava installed; the core environment must not" >&2; exit 1; }
echo "$want" > "$stamp"
echo "[setup] $venv ready"
