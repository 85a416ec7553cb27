#!/usr/bin/env bash
# The GPU-speed session in one device call: benchmarks of the BVH kinds on the standard views
# (each BIN_DIR a build of its own, e.g. variants of one change), then Nsight Compute profiles of
# the trace kernels named in PROFILE. Writes JSON-lines records, logs and ncu reports to OUT.
#   bench/gpu_speed_session.sh SCENES OUT COMMIT BIN_DIR [BIN_DIR...]
#   env: SCENES_LIST (conference,sponza,dragon), ACCELS (bvh,cwbvh), KERNELS (megakernel,persistent),
#        KINDS (primary,shadow,ao,diffuse), BUILDERS (sah), RUNS (10), EXTRA (more bench options),
#        EXTRA_<bin folder name> (options for that build only),
#        PROFILE ("scene:accel:kernel:kind ..." profiled with the first BIN_DIR), NCU_SECTIONS
set -uo pipefail
SCENES=$1 OUT=$2 COMMIT=$3; shift 3
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,clocks.sm,clocks.mem,temperature.gpu,power.draw --format=csv | tee "$OUT/session.log"
for BIN in "$@"; do
  tag=$(basename "$BIN")
  extra_var="EXTRA_${tag//[^A-Za-z0-9]/_}"; extra_tag=${!extra_var:-}
  echo "== bench $tag" | tee -a "$OUT/session.log"
  "$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "${SCENES_LIST:-conference,sponza,dragon}" --accel "${ACCELS:-bvh,cwbvh}" \
    --builder "${BUILDERS:-sah}" --kernel "${KERNELS:-megakernel,persistent}" --ray-kind "${KINDS:-primary,shadow,ao,diffuse}" \
    --device cuda --runs "${RUNS:-10}" --validate 1000 ${EXTRA:-} $extra_tag --out "$OUT/bench-$tag.jsonl" --commit "$COMMIT-$tag" 2>&1 \
    | grep -E "Mrays|FAIL|rror" | tee -a "$OUT/session.log"
done
BIN=$1
for p in ${PROFILE:-}; do
  IFS=: read -r sc ac ke ki <<<"$p"
  echo "== ncu $p" | tee -a "$OUT/session.log"
  sections=${NCU_SECTIONS:-"SpeedOfLight MemoryWorkloadAnalysis Occupancy WarpStateStats SchedulerStats LaunchStats"}
  args=(); for s in $sections; do args+=(--section "$s"); done
  timeout 300 ncu "${args[@]}" -k regex:trace --launch-skip 1 --launch-count 1 \
    "$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "$sc" --accel "$ac" --kernel "$ke" --ray-kind "$ki" \
    --device cuda --runs 1 --warmup 1 --validate 10 --out /tmp/ncu-bench.jsonl 2>&1 > "$OUT/ncu-$sc-$ac-$ke-$ki.txt"
  grep -E "Duration|Registers|Achieved Occupancy|L1/TEX Hit|L2 Hit|Memory Throughput|Compute \(SM\)|Stall|Issued Warp|No Eligible|Theoretical Occ|Local" "$OUT/ncu-$sc-$ac-$ke-$ki.txt" | head -40 | tee -a "$OUT/session.log"
done
