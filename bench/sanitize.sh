#!/usr/bin/env bash
# The GPU tests under compute-sanitizer's four tools (memcheck, racecheck, initcheck, synccheck) on a
# GPU machine. A missing compute-sanitizer is a failure, not a pass. Writes one log per tool and a
# summary to OUT; exits non-zero when any tool reports an error or is missing.
#   bench/sanitize.sh BIN_DIR SCENES_DIR OUT_DIR
# SANITIZE_FILTER (gtest filter) picks the tests; the default runs every kernel (all structures,
# kernel organisations, brute-force mappings, renderer, device-pointer queries) on small scenes and
# leaves out the full-size scenes (minutes under the sanitizer) and the two tests that fill device
# memory on purpose (the sanitizer's own allocations change what is free), which run without it.
set -uo pipefail
BIN=$1 SCENES=$2 OUT=$3
mkdir -p "$OUT"
export CUTRACE_SCENES=$SCENES
CS=$(command -v compute-sanitizer || true)
[ -z "$CS" ] && [ -x /usr/local/cuda/bin/compute-sanitizer ] && CS=/usr/local/cuda/bin/compute-sanitizer
if [ -z "$CS" ]; then
  echo "FAILED: compute-sanitizer not found (PATH, /usr/local/cuda/bin)" | tee "$OUT/sanitize_summary.txt"
  exit 1
fi
FILTER=${SANITIZE_FILTER:-'Scenes/GpuAccelOracle.*/teapot_ply:Scenes/GpuAccelOracle.*/sphere_far:Gpu.BruteForce*:Gpu.RenderMatchesCpu:Gpu.DevicePointerQueries:Gpu.OutOfMemoryNamesNeededAndFreeBytes:GpuAccel.TraversalStatistics*'}
"$CS" --version | head -2 | tee "$OUT/sanitize_summary.txt"
echo "filter: $FILTER" | tee -a "$OUT/sanitize_summary.txt"
status=0
for tool in memcheck racecheck initcheck synccheck; do
  extra=()
  [ "$tool" = memcheck ] && extra=(--leak-check full)
  start=$(date +%s)
  timeout "${SANITIZE_TIMEOUT:-600}" "$CS" --tool "$tool" "${extra[@]}" --error-exitcode 17 "$BIN/cutrace_gpu_tests" --gtest_filter="$FILTER" > "$OUT/sanitize_$tool.log" 2>&1
  rc=$?
  secs=$(( $(date +%s) - start ))
  summary=$(grep -E "ERROR SUMMARY|RACECHECK SUMMARY|LEAK SUMMARY" "$OUT/sanitize_$tool.log" | tail -2 | tr '\n' ' ')
  tests=$(grep -E "^\[  PASSED  \]|^\[  FAILED  \]" "$OUT/sanitize_$tool.log" | head -2 | tr '\n' ' ')
  echo "$tool: exit $rc, ${secs}s, $summary $tests" | tee -a "$OUT/sanitize_summary.txt"
  [ "$rc" -ne 0 ] && status=1
done
exit $status
