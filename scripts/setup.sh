#!/usr/bin/env bash
# Set-up for a fresh machine; idempotent (a second run only checks).
#
#   scripts/setup.sh          what the `dac` binary needs at build and run time
#   scripts/setup.sh --tests  also the Python venv for the parity tests
#
# Everything comes from the package registries: Debian packages, PyPI wheels
# (MuJoCo's shared library and Gymnasium's model files are taken out of their
# wheels), crates.io. Nothing downloads at run time.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
want_tests=0
[ "${1:-}" = "--tests" ] && want_tests=1

# --- Debian packages --------------------------------------------------------
# libhdf5-dev: the `hdf5` crate (hdf5-metno) finds Debian's serial HDF5 1.10
# through pkg-config (hdf5.pc -> /usr/include/hdf5/serial) and links
# libhdf5_serial.so.103 from the default library path, so neither HDF5_DIR
# nor an rpath is needed.
apt_pkgs=(pkg-config fonts-dejavu-core libhdf5-dev python3-venv unzip)
missing=()
for p in "${apt_pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# --- MuJoCo 3.17.0 library and Gymnasium 1.4.0 model files -------------------
deps="$root/.deps"
mj_lib="$deps/mujoco/lib"
mj_assets="$deps/mujoco/assets"
if [ ! -e "$mj_lib/libmujoco.so" ] || [ ! -e "$mj_assets/hopper.xml" ]; then
  echo "setup: fetching mujoco==3.17.0 and gymnasium==1.4.0 wheels from PyPI"
  mkdir -p "$deps/wheels" "$mj_lib" "$mj_assets"
  python3 -m pip download -q --no-deps --only-binary=:all: -d "$deps/wheels" mujoco==3.17.0 gymnasium==1.4.0
  tmp=$(mktemp -d)
  unzip -q -o "$deps"/wheels/mujoco-3.17.0-*.whl 'mujoco/libmujoco.so*' -d "$tmp"
  cp "$tmp"/mujoco/libmujoco.so.3.17.0 "$mj_lib/"
  ln -sf libmujoco.so.3.17.0 "$mj_lib/libmujoco.so"
  unzip -q -o "$deps"/wheels/gymnasium-1.4.0-*.whl \
    'gymnasium/envs/mujoco/assets/hopper.xml' \
    'gymnasium/envs/mujoco/assets/walker2d.xml' \
    'gymnasium/envs/mujoco/assets/half_cheetah.xml' -d "$tmp"
  cp "$tmp"/gymnasium/envs/mujoco/assets/{hopper,walker2d,half_cheetah}.xml "$mj_assets/"
  rm -rf "$tmp"
fi

# --- Python venv for parity tests --------------------------------------------
if [ $want_tests -eq 1 ]; then
  venv="$root/.venv"
  req="$root/scripts/requirements-test.txt"
  stamp="$venv/.requirements.sha"
  sum=$(sha256sum "$req" | cut -d' ' -f1)
  if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$sum" ]; then
    echo "setup: creating the test venv (.venv) from $req"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q --upgrade pip >/dev/null
    "$venv/bin/pip" install -q -r "$req"
    echo "$sum" > "$stamp"
  fi
fi
echo "setup: ok"
