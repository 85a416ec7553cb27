#!/usr/bin/env bash
# GPU BVH builders (lbvh, ploc) on a GPU machine: their GPU tests (GPU tree = host tree byte for
# byte, GPU-built tracers = brute force, Dragon build time), the benchmark with the builders as an
# axis, and the build statistics of `cutrace info`. Takes a folder with prebuilt binaries
# (cutrace, cutrace_gpu_tests) and a scenes folder; writes logs and result files to OUT.
#   bench/gpu_build_check.sh BIN_DIR SCENES_DIR OUT_DIR [COMMIT]
set -uo pipefail
BIN=$1 SCENES=$2 OUT=$3 COMMIT=${4:-unknown}
mkdir -p "$OUT"
export CUTRACE_SCENES=$SCENES
LOG=$OUT/gpu_build_check.log
nvidia-smi --query-gpu=name,clocks.sm,clocks.mem,temperature.gpu,power.draw --format=csv 2>&1 | tee "$LOG"

echo "== GPU build tests" | tee -a "$LOG"
"$BIN/cutrace_gpu_tests" --gtest_filter='*GpuBuild*' 2>&1 | tee "$OUT/gpu_build_tests.log" |
  grep -E "^\[  (PASSED|FAILED|  OK|  SKIPPED)|\[ (gpu build|dragon)|Failure|Which is|Expected|FAILED TEST" | tee -a "$LOG" | tail -80

echo "== build statistics (cutrace info)" | tee -a "$LOG"
for dev in cuda cpu; do
  "$BIN/cutrace" info "$SCENES/dragon.ply" --accel bvh,cwbvh --builder sah,lbvh,ploc --device $dev 2>&1 | tail -7 | tee -a "$LOG"
  "$BIN/cutrace" info "$SCENES/conference.ply" --accel bvh --builder sah,lbvh,ploc --device $dev 2>&1 | tail -4 | tee -a "$LOG"
done
"$BIN/cutrace" info "$SCENES/dragon.ply" --accel bvh --builder ploc --device cuda --json > "$OUT/info-dragon-ploc-cuda.json" 2>&1

echo "== benchmark: builders as an axis (build_ms of lbvh/ploc = the GPU build kernels)" | tee -a "$LOG"
"$BIN/cutrace" bench --scenes-dir "$SCENES" --builder sah,lbvh,ploc --accel bvh --device cuda --scene conference,dragon \
  --ray-kind primary --runs 10 --out "$OUT/bench-builders-cuda.jsonl" --commit "$COMMIT" 2>&1 | tail -8 | tee -a "$LOG"
"$BIN/cutrace" bench --scenes-dir "$SCENES" --builder sah,lbvh,ploc --accel bvh-stackless,cwbvh --device cuda --scene conference,dragon \
  --ray-kind primary,diffuse --runs 10 --out "$OUT/bench-builders-wide-cuda.jsonl" --commit "$COMMIT" 2>&1 | tail -14 | tee -a "$LOG"
echo "results in $OUT" | tee -a "$LOG"
