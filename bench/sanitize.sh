#!/usr/bin/env bash
# The GPU tests under compute-sanitizer's four tools (memcheck, racecheck, initcheck, synccheck) on a
# GPU machine. A missing compute-sanitizer is a failure, not a pass. Writes one log per tool and a
# summary to OUT; exits non-zero when any tool reports an error or is missing.
#   bench/sanitize.sh BIN_DIR SCENES_DIR OUT_DIR
# SANITIZE_FILTER (gtest filter) picks the tests; the default is the whole GPU suite (every
# structure, kernel organisation, brute-force mapping, GPU builder, the renderer, device-pointer
# queries, full-size scenes) except the two tests that measure free device memory to the byte
# (1000 build/destroy cycles; a scene larger than free memory), which the sanitizer's own device
# allocations would upset; they run without it in the normal suite. SANITIZE_PARALLEL=1 runs the
# four tools at once (one process each on the same GPU) instead of one after another;
# SANITIZE_FILTER_<tool> (e.g. SANITIZE_FILTER_racecheck) overrides the filter for one tool.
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
FILTER=${SANITIZE_FILTER:-'*:-Gpu.ThousandBuildDestroyCyclesLeaveDeviceMemoryWhereItStarted:Gpu.SceneLargerThanFreeMemoryFailsCleanlyAndASmallerOneWorks'}
"$CS" --version | head -2 | tee "$OUT/sanitize_summary.txt"
echo "filter: $FILTER" | tee -a "$OUT/sanitize_summary.txt"
run_tool() {
  local tool=$1 extra=() start rc filter_var="SANITIZE_FILTER_$1" filter
  filter=${!filter_var:-$FILTER}
  [ "$tool" = memcheck ] && extra=(--leak-check full)
  start=$(date +%s)
  timeout "${SANITIZE_TIMEOUT:-600}" "$CS" --tool "$tool" "${extra[@]}" --error-exitcode 17 "$BIN/cutrace_gpu_tests" \
    --gtest_filter="$filter" > "$OUT/sanitize_$tool.log" 2>&1
  rc=$?
  echo "$rc $(( $(date +%s) - start ))" > "$OUT/.sanitize_$tool.rc"
}
tools=(memcheck racecheck initcheck synccheck)
if [ "${SANITIZE_PARALLEL:-0}" = 1 ]; then
  for tool in "${tools[@]}"; do run_tool "$tool" & done
  wait
else
  for tool in "${tools[@]}"; do run_tool "$tool"; done
fi
status=0
for tool in "${tools[@]}"; do
  read -r rc secs < "$OUT/.sanitize_$tool.rc"
  rm -f "$OUT/.sanitize_$tool.rc"
  summary=$(grep -E "ERROR SUMMARY|RACECHECK SUMMARY|LEAK SUMMARY" "$OUT/sanitize_$tool.log" | tail -2 | tr '\n' ' ')
  tests=$(grep -E "^\[  PASSED  \]|^\[  FAILED  \]" "$OUT/sanitize_$tool.log" | head -2 | tr '\n' ' ')
  filter_var="SANITIZE_FILTER_$tool"
  echo "$tool: exit $rc, ${secs}s, ${!filter_var:+filter ${!filter_var}, }$summary $tests" | tee -a "$OUT/sanitize_summary.txt"
  [ "$rc" -ne 0 ] && status=1
done
exit $status
