#!/usr/bin/env bash
# Creates (or refreshes) the project's virtual environment .venv/ with CPython 3.10 and the pinned
# versions in constraints.txt. lava-nc 0.10 / lava-dl 0.6 import only on CPython 3.10.
# Idempotent: a stamp of constraints.txt + pyproject.toml skips the install when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."

find_python310() {
  local c
  for c in "${PYTHON310:-}" python3.10 \
           "$(pyenv root 2>/dev/null)"/versions/3.10*/bin/python3.10 \
           /root/.pyenv/versions/3.10*/bin/python3.10 /usr/local/bin/python3.10 /usr/bin/python3.10; do
    [ -n "$c" ] || continue
    if "$c" -c 'import sys; assert sys.version_info[:2] == (3, 10)' >/dev/null 2>&1; then
      echo "$c"; return 0
    fi
  done
  return 1
}

if [ -x .venv/bin/python ] && ! .venv/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 10)' 2>/dev/null; then
  echo "error: .venv/ is not CPython 3.10 (lava-nc 0.10 needs python3.10); remove .venv/ and rerun" >&2
  exit 1
fi

stamp=".venv/.snn-deploy-stamp"
want=$(cat constraints.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

# Open3D's wheel links against the system libusb (normals/FPFH in the classical baseline).
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "[setup] installing libusb-1.0-0 (needed by open3d)"
  if command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0) >/dev/null \
      || { echo "error: could not apt-get install libusb-1.0-0 (open3d needs it)" >&2; exit 1; }
  else
    echo "error: libusb-1.0.so.0 missing and no apt-get; install libusb-1.0 for open3d" >&2; exit 1
  fi
fi

if [ ! -x .venv/bin/python ]; then
  py=$(find_python310) || {
    echo "error: python3.10 not found. lava-nc 0.10.0 and lava-dl 0.6.0 need CPython 3.10;" \
         "install python3.10 or set PYTHON310=/path/to/python3.10" >&2; exit 1; }
  echo "[setup] creating .venv with $py"
  "$py" -m venv .venv
fi

echo "[setup] installing pinned dependencies (first time: a few minutes, ~6 GB)"
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade "pip<25"
# (pip warns about this image's absent local index folders; those lines are noise)
.venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[dev]" \
  2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
# unittest2 (a lava-dl dependency) drags in the argparse backport, which shadows the standard
# library and breaks pytest: remove it.
.venv/bin/python -m pip uninstall -y -q argparse >/dev/null 2>&1 || true
.venv/bin/python -m pip show argparse >/dev/null 2>&1 && { echo "error: argparse backport still installed" >&2; exit 1; }
echo "$want" > "$stamp"
echo "[setup] .venv ready"
