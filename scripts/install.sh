#!/usr/bin/env bash
# One-command setup on Debian 12: installs the build dependencies (Debian packages), configures
# and builds cutrace (CUDA backend when nvcc is found), and renders the built-in demo scene to
# demo.png — on the GPU when one is usable, else on all CPU cores.
#   scripts/install.sh            # deps + build + demo render
#   CUTRACE_SKIP_APT=1 ...        # skip apt (dependencies already installed)
#   CUTRACE_BUILD_DIR=build-x ... # another build folder (default: build)
#   CUTRACE_PEERS=1 ...           # also the optional benchmark peers: Debian's libembree-dev (Embree 3)
#                                 # and -DCUTRACE_PEERS=ON (bench/peers/; the main build never needs it)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${CUTRACE_BUILD_DIR:-build}

PACKAGES=(cmake ninja-build g++ pkg-config zlib1g-dev nlohmann-json3-dev libcli11-dev libtinygltf-dev
          libstb-dev libtinyexr-dev libgtest-dev python3 python3-dev python3-pip
          clang libclang-rt-14-dev  # clang + its fuzzer/sanitizer runtime: the loader fuzzers (tests/fuzz)
          libusb-1.0-0)  # loaded by Open3D's module (open3d-cpu below)
PEER_ARGS=""
if [ "${CUTRACE_PEERS:-0}" = 1 ]; then  # optional peer dependency
  PACKAGES+=(libembree-dev)
  PEER_ARGS="-DCUTRACE_PEERS=ON"
fi
if [ "${CUTRACE_SKIP_APT:-0}" != 1 ]; then
  missing=()
  for p in "${PACKAGES[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if [ ${#missing[@]} -gt 0 ]; then
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
  fi
fi

# Python build and test dependencies, from PyPI: the package `cutrace` (python/) is built by the
# same CMake build (scripts/test.sh) or by `pip install .`; matplotlib draws bench/report.py's plots;
# ray runs cutrace.distributed (and its tests, on a local cluster), pyyaml reads the Kubernetes recipe;
# mitsuba (Mitsuba 3) is the independent renderer tests/python/test_render_mitsuba.py compares with;
# open3d-cpu is what tests/python/test_open3d_parity.py compares the queries with
if ! python3 -c "import nanobind, scikit_build_core, numpy, pytest, matplotlib, ray, yaml, mitsuba, open3d" >/dev/null 2>&1; then
  PIP_BREAK_SYSTEM_PACKAGES=1 PIP_ROOT_USER_ACTION=ignore python3 -m pip install --quiet nanobind scikit-build-core numpy pytest matplotlib ray pyyaml mitsuba open3d-cpu
fi

# nvcc is used when present (a CUDA toolkit on PATH or in /usr/local/cuda)
if ! command -v nvcc >/dev/null 2>&1 && [ -x /usr/local/cuda/bin/nvcc ]; then export PATH=/usr/local/cuda/bin:$PATH; fi

# with the Python module from the start, so scripts/test.sh builds on this folder without reconfiguring
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCUTRACE_PYTHON=ON "-DPython_EXECUTABLE=$(command -v python3)" \
  $PEER_ARGS ${CUTRACE_CMAKE_ARGS:-}
cmake --build "$BUILD_DIR" -j"$(nproc)"
"$BUILD_DIR/cutrace" render demo -o demo.png --width 640 --height 480
echo "cutrace: built in $BUILD_DIR/, demo render written to demo.png"
