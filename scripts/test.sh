#!/usr/bin/env bash
# Runs every test: builds what changed, then the C++ suites through CTest in parallel (the GPU suite
# skips itself without a usable CUDA device; tests needing the shared scenes skip without them), then
# a short run of the loader fuzzers (tests/fuzz/run_fuzz.sh, clang + libFuzzer with ASan/UBSan in
# build-fuzz; fails when clang is missing), then the Python package's tests with pytest (its module
# built in the same build folder, CUDA tests skipped without a device). Run scripts/install.sh once first.
#   CUTRACE_SCENES=/path/to/scenes   where the shared scenes are (default: ../shared/scenes)
#   CUTRACE_FUZZ_SECONDS=N           seconds per fuzzer (default 20)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${CUTRACE_BUILD_DIR:-build}
if ! command -v nvcc >/dev/null 2>&1 && [ -x /usr/local/cuda/bin/nvcc ]; then export PATH=/usr/local/cuda/bin:$PATH; fi
PY_ARGS=(-DCUTRACE_PYTHON=ON "-DPython_EXECUTABLE=$(command -v python3)")
[ -f "$BUILD_DIR/build.ninja" ] || cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release ${CUTRACE_CMAKE_ARGS:-} "${PY_ARGS[@]}"
grep -q '^CUTRACE_PYTHON:BOOL=ON' "$BUILD_DIR/CMakeCache.txt" || cmake -S . -B "$BUILD_DIR" "${PY_ARGS[@]}"
cmake --build "$BUILD_DIR" -j"$(nproc)"
# every gtest test is a CTest test of its own (unit.*, verify.*, gpu.*, plus layering.* and install.*):
# run them as many at a time as there are cores, the slowest first once CTest has timed them
ctest --test-dir "$BUILD_DIR" --output-on-failure -j"$(nproc)"
tests/fuzz/run_fuzz.sh "${CUTRACE_FUZZ_SECONDS:-20}"
# the package as staged by the build: $BUILD_DIR/python/cutrace (module, .py files, the CLI)
PYTHONPATH="$(cd "$BUILD_DIR" && pwd)/python${PYTHONPATH:+:$PYTHONPATH}" python3 -m pytest tests/python -q
