#!/usr/bin/env bash
# Everything a GPU machine run needs, in one go: the GPU tests, GPU renders, and the brute-force
# benchmark. Takes a folder with prebuilt binaries (cutrace, cutrace_gpu_tests) and a scenes
# folder; writes logs, images and result files to OUT.
#   bench/gpu_session.sh BIN_DIR SCENES_DIR OUT_DIR [COMMIT]
set -uo pipefail
BIN=$1 SCENES=$2 OUT=$3 COMMIT=${4:-unknown}
mkdir -p "$OUT"
export CUTRACE_SCENES=$SCENES
nvidia-smi --query-gpu=name,clocks.sm,clocks.mem,temperature.gpu,power.draw --format=csv | tee "$OUT/session.log"
echo "== GPU tests"
"$BIN/cutrace_gpu_tests" 2>&1 | tee -a "$OUT/session.log" | grep -E "^\[  (PASSED|FAILED|  OK|  SKIPPED)|Failure|Which is|FAILED TEST" | tail -40
echo "== verify suite at full size (CUTRACE_VERIFY_SCALE=full CUTRACE_VERIFY_DEVICES=cpu,cuda)"
[ -x "$BIN/cutrace_verify" ] && "$(dirname "$0")/verify_full.sh" "$BIN" "$SCENES" "$OUT" | tail -60
echo "== renders"
"$BIN/cutrace" render demo -o "$OUT/demo_gpu.png" --device cuda --width 640 --height 480 2>&1 | tail -3
"$BIN/cutrace" render "$SCENES/cornell_box/CornellBox-Sphere.obj" -o "$OUT/cornell_sphere_gpu.png" --device cuda --width 512 --height 512 2>&1 | tail -3
"$BIN/cutrace" render "$SCENES/conference.ply" -o /tmp/conference_gpu_brute.png --device cuda --width 1920 --height 1080 \
   --view "$SCENES/views.json:conference" --accel brute 2>&1 | tail -3
"$BIN/cutrace" render "$SCENES/conference.ply" -o "$OUT/conference_gpu_bvh.png" --device cuda --width 1920 --height 1080 \
   --view "$SCENES/views.json:conference" --accel bvh 2>&1 | tail -3
for a in grid hgrid bvh-stackless kdtree; do
  "$BIN/cutrace" render "$SCENES/conference.ply" -o /tmp/conference_gpu_$a.png --device cuda --width 1920 --height 1080 \
     --view "$SCENES/views.json:conference" --accel $a 2>&1 | tail -1
done
for a in brute grid hgrid bvh-stackless kdtree; do
  cmp -s /tmp/conference_gpu_$a.png "$OUT/conference_gpu_bvh.png" && echo "conference render: $a identical to bvh" || echo "conference render: $a DIFFERS from bvh"
done
echo "== brute-force benchmark (primary rays, the three thread mappings)"
"$BIN/cutrace" bench --scenes-dir "$SCENES" --scene conference --accel brute --ray-kind primary --device cuda \
   --runs "${BRUTE_RUNS:-3}" --out "$OUT/bench-brute-cuda.jsonl" --commit "$COMMIT" 2>&1 | tail -4
"$BIN/cutrace" bench --scenes-dir "$SCENES" --scene conference --accel brute --ray-kind primary --device cpu \
   --width 240 --height 135 --runs 1 --warmup 0 --validate 300 --out "$OUT/bench-brute-cpu.jsonl" --commit "$COMMIT" 2>&1 | tail -2
echo "== structures benchmark"
"$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "${BENCH_SCENES:-conference,dragon}" --accel "${BENCH_ACCELS:-grid,hgrid,bvh,bvh-stackless,kdtree,cwbvh}" \
   --kernel "${BENCH_KERNELS:-megakernel,persistent,wavefront}" --ray-kind "${BENCH_KINDS:-primary,shadow,ao,diffuse}" --device cuda --runs 10 \
   --out "$OUT/bench-accel-cuda.jsonl" --commit "$COMMIT" 2>&1 | tail -20
"$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "${BENCH_SCENES:-conference,dragon}" --accel "${BENCH_ACCELS:-grid,hgrid,bvh,bvh-stackless,kdtree}" \
   --ray-kind primary --device cpu --runs 3 --out "$OUT/bench-accel-cpu.jsonl" --commit "$COMMIT" 2>&1 | tail -8
