# Shared by scripts/setup_env.sh (.venv/, CPython 3.10 with Lava) and scripts/setup_env_core.sh
# (.venv-core3XX/, the core without Lava): sourced, not run.

# find_python 3.10: prints an interpreter of exactly that version ($PYTHON310 / $PYTHON312 ... first).
find_python() {
  local want=$1 c override
  override="PYTHON${want//./}"
  for c in "${!override:-}" "python$want" \
           "$(pyenv root 2>/dev/null)"/versions/"$want".*/bin/"python$want" \
           /root/.pyenv/versions/"$want".*/bin/"python$want" \
           /usr/local/bin/"python$want" /usr/bin/"python$want"; do
    [ -n "$c" ] || continue
    if "$c" -c "import sys; assert '%d.%d' % sys.version_info[:2] == '$want'" >/dev/null 2>&1; then
      echo "$c"; return 0
    fi
  done
  return 1
}

# Open3D's wheel links against the system libusb (normals/FPFH in the classical baseline).
ensure_libusb() {
  if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    echo "[setup] installing libusb-1.0-0 (needed by open3d)"
    if command -v apt-get >/dev/null 2>&1; then
      (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0) >/dev/null \
        || { echo "error: could not apt-get install libusb-1.0-0 (open3d needs it)" >&2; return 1; }
    else
      echo "error: libusb-1.0.so.0 missing and no apt-get; install libusb-1.0 for open3d" >&2; return 1
    fi
  fi
}

# pip_install VENV CONSTRAINTS EXTRAS: the checkout, editable, with the pins of CONSTRAINTS.
# (pip warns about this image's absent local index folders; those lines are noise)
pip_install() {
  "$1/bin/python" -m pip install -q --disable-pip-version-check --upgrade "pip<25" \
    2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
  "$1/bin/python" -m pip install -q --disable-pip-version-check -c "$2" -e ".[$3]" \
    2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
}
