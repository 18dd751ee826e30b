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
# libegl1, libegl-mesa0, libgl1-mesa-dri: `dac record`'s offscreen OpenGL
# (glvnd's EGL, Mesa's EGL vendor and its llvmpipe software rasteriser, so no
# GPU or display is needed); mujoco-rs loads libEGL.so.1 at run time.
# With --tests, slurm-wlm and munge too: tests/it/sweep_slurm.rs submits a sweep
# to a one-node cluster on localhost (scripts/slurm-up.sh starts it); and
# ffmpeg, which `dac record --format mp4` encodes with and whose ffprobe the
# tests read the mp4 with (without it `dac record` still writes GIFs).
apt_pkgs=(pkg-config fonts-dejavu-core libhdf5-dev python3-pip python3-venv unzip
          libegl1 libegl-mesa0 libgl1-mesa-dri)
if [ $want_tests -eq 1 ]; then apt_pkgs+=(slurm-wlm munge ffmpeg); fi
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

# --- MuJoCo 3.17.0 library, Gymnasium 1.4.0's and D4RL 1.1's model files ----
# mujoco-rs =7.0.0 links libmujoco.so from .deps/mujoco/lib (see the [env]
# entry in .cargo/config.toml; build.rs adds an rpath to it) and checks at run
# time that it is 3.17.0. The wheel is the same library for every CPython, so
# ask pip for the cp311 one whatever python3 is here.
deps="$root/.deps"
mj_lib="$deps/mujoco/lib"
mj_assets="$deps/mujoco/assets"
# walker2d_v5.xml: Gymnasium's Walker2d-v5 model (both feet friction 1.9).
xmls=(hopper.xml walker2d.xml walker2d_v5.xml half_cheetah.xml ant.xml)
have_mujoco=1
[ -f "$mj_lib/libmujoco.so.3.17.0" ] && [ -e "$mj_lib/libmujoco.so" ] || have_mujoco=0
for x in "${xmls[@]}"; do [ -f "$mj_assets/$x" ] || have_mujoco=0; done
# D4RL's own ant model (antmaze's d4rl flavour), from the d4rl==1.1 wheel.
[ -f "$mj_assets/d4rl_ant.xml" ] || have_mujoco=0
if [ $have_mujoco -eq 0 ]; then
  echo "setup: fetching mujoco==3.17.0 and gymnasium==1.4.0 wheels from PyPI"
  case "$(uname -m)" in
    x86_64) plat=manylinux_2_28_x86_64 ;;
    aarch64) plat=manylinux_2_28_aarch64 ;;
    *) echo "setup: no MuJoCo wheel for $(uname -m)" >&2; exit 1 ;;
  esac
  mkdir -p "$deps/wheels" "$mj_lib" "$mj_assets"
  python3 -m pip download -q --no-deps --only-binary=:all: -d "$deps/wheels" \
    --platform "$plat" --python-version 3.11 --implementation cp --abi cp311 mujoco==3.17.0
  python3 -m pip download -q --no-deps --only-binary=:all: -d "$deps/wheels" gymnasium==1.4.0
  mj_whl=$(ls "$deps"/wheels/mujoco-3.17.0-cp311-*.whl | head -n 1)
  tmp=$(mktemp -d)
  unzip -q -o "$mj_whl" 'mujoco/libmujoco.so.3.17.0' -d "$tmp"
  cp "$tmp"/mujoco/libmujoco.so.3.17.0 "$mj_lib/"
  ln -sf libmujoco.so.3.17.0 "$mj_lib/libmujoco.so"
  unzip -q -o "$deps"/wheels/gymnasium-1.4.0-py3-none-any.whl \
    "${xmls[@]/#/gymnasium/envs/mujoco/assets/}" -d "$tmp"
  for x in "${xmls[@]}"; do cp "$tmp/gymnasium/envs/mujoco/assets/$x" "$mj_assets/"; done
  python3 -m pip download -q --no-deps --only-binary=:all: -d "$deps/wheels" d4rl==1.1
  unzip -q -o "$deps"/wheels/d4rl-1.1-py3-none-any.whl 'd4rl/locomotion/assets/ant.xml' -d "$tmp"
  cp "$tmp/d4rl/locomotion/assets/ant.xml" "$mj_assets/d4rl_ant.xml"
  rm -rf "$tmp"
fi

# --- gymnasium-robotics 1.4.2's Adroit hand and Franka kitchen models -------
# Pen (adroit_hand: adroit_pen.xml with its includes, meshes and textures)
# and kitchen (kitchen_franka) for issue 23's environments; both load
# unchanged in MuJoCo 3.17 (tests/it/env_mujoco.rs).
robo_assets="$mj_assets/gymnasium_robotics"
if [ ! -f "$robo_assets/adroit_hand/adroit_pen.xml" ] \
  || [ ! -f "$robo_assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml" ]; then
  echo "setup: taking the adroit_hand and kitchen_franka models out of gymnasium-robotics==1.4.2"
  mkdir -p "$deps/wheels" "$robo_assets"
  python3 -m pip download -q --no-deps --only-binary=:all: -d "$deps/wheels" gymnasium-robotics==1.4.2
  robo_whl=$(ls "$deps"/wheels/gymnasium_robotics-1.4.2-*.whl | head -n 1)
  tmp=$(mktemp -d)
  unzip -q -o "$robo_whl" 'gymnasium_robotics/envs/assets/adroit_hand/*' \
    'gymnasium_robotics/envs/assets/kitchen_franka/*' -d "$tmp"
  rm -rf "$robo_assets/adroit_hand" "$robo_assets/kitchen_franka"
  cp -r "$tmp/gymnasium_robotics/envs/assets/adroit_hand" "$robo_assets/"
  cp -r "$tmp/gymnasium_robotics/envs/assets/kitchen_franka" "$robo_assets/"
  rm -rf "$tmp"
fi
# D4RL's kitchen flavour: the same model with the robot's pedestal visual
# only (D4RL's own model gives it class panda_viz, contype 0), written next
# to the original so that its includes resolve.
kitchen_dir="$robo_assets/kitchen_franka/kitchen_assets"
pedestal="<geom type='cylinder' size='.120 .90' pos='-.04 0 -0.90'/>"
if [ ! -f "$kitchen_dir/kitchen_env_model_d4rl.xml" ]; then
  grep -qF "$pedestal" "$kitchen_dir/kitchen_env_model.xml" \
    || { echo "setup: the kitchen model's pedestal line is not where expected" >&2; exit 1; }
  sed "s|$pedestal|<geom type='cylinder' size='.120 .90' pos='-.04 0 -0.90' contype='0' conaffinity='0'/>|" \
    "$kitchen_dir/kitchen_env_model.xml" > "$kitchen_dir/kitchen_env_model_d4rl.xml.tmp"
  mv "$kitchen_dir/kitchen_env_model_d4rl.xml.tmp" "$kitchen_dir/kitchen_env_model_d4rl.xml"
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
  # The Python API: the extension (python/, pyo3) built into the venv as an
  # editable install; maturin rebuilds only what changed.
  echo "setup: building the Python extension into .venv (maturin develop --release)"
  (cd "$root/python" && VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" \
    maturin develop --release -q 2>&1 | grep -v "Failed to set rpath" || true)
  "$venv/bin/python" -c "import dac" || { echo "setup: the dac Python package does not import" >&2; exit 1; }
fi
echo "setup: ok"
