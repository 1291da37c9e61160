#!/usr/bin/env bash
# Install every Debian package that building and testing denoise need. Idempotent: when all packages
# are present it only checks and exits (no apt-get update, no network). Run as root (or with sudo).
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config ccache
  libode-dev          # physics
  libeigen3-dev       # tensors and linear algebra
  libdnnl-dev         # oneDNN: the matrix products (lib/nn/gemm.cpp; without it, Eigen's)
  libopencv-dev       # image and video I/O
  libosmesa6-dev      # offscreen OpenGL rendering
  libcli11-dev        # command-line parsing
  doctest-dev         # unit tests
  libtomlplusplus-dev # TOML configuration files
  nlohmann-json3-dev  # checkpoint state files
  opencv-doc          # examples/data/*.avi: the built-in natural videos for distractors
  python3             # the ctypes example and the sweep driver (bench/paper/sweep.py)
  parallel            # GNU parallel: the sweep driver's local runs
  libopenmpi-dev      # Open MPI: data-parallel training over processes (lib/dist; without it, one process)
  openmpi-bin         # mpirun: the 2-process tests
  abigail-tools       # abidw/abidiff: the ABI check against tests/abi/libdenoise.abi
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
