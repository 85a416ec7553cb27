#!/usr/bin/env bash
# Path-tracing speed records (docs/rendering.md, bench/report.py's "Path tracing" section):
# `cutrace render --integrator path` at 1920×1080, depth 8, with both pipelines (megakernel,
# wavefront), on the Conference (OBJ + MTL, its standard view and point light), the Cornell box and
# the Toy Car glTF (its standard view and environment map); one JSON line per render in
# OUT/render-DEVICE.jsonl (samples/s, rays/s with every extension and shadow ray counted). Checks
# that the two pipelines wrote the same image, and records the `bench` diffuse-ray rate of the
# Conference view for the ratio (path tracer rays/s ≥ 0.5 × diffuse rays/s).
#   bench/render_records.sh BIN_DIR SCENES OUT DEVICE [SPP]      (DEVICE: cuda or cpu; SPP default 16)
#   env: ACCEL (bvh), BUILDER (sah), THREADS (0: all cores)
set -euo pipefail
BIN=$1 SCENES=$2 OUT=$3 DEVICE=$4 SPP=${5:-16}
mkdir -p "$OUT"
REC="$OUT/render-$DEVICE.jsonl"
common=(--integrator path --width 1920 --height 1080 --max-depth 8 --spp "$SPP" --device "$DEVICE"
        --accel "${ACCEL:-bvh}" --builder "${BUILDER:-sah}" --threads "${THREADS:-0}" -q --record "$REC")
render() {  # name scene [options...]
  local name=$1 scene=$2; shift 2
  for p in megakernel wavefront; do
    "$BIN/cutrace" render "$scene" -o "$OUT/$name-$DEVICE-$p.exr" --pipeline "$p" "${common[@]}" "$@"
  done
  if cmp -s "$OUT/$name-$DEVICE-megakernel.exr" "$OUT/$name-$DEVICE-wavefront.exr"; then
    echo "$name: wavefront image identical to the megakernel's"
  else
    echo "$name: wavefront image DIFFERS from the megakernel's"
  fi
}
render conference "$SCENES/conference/conference.obj" --view "$SCENES/views.json:conference"
render cornell "$SCENES/cornell_box/CornellBox-Original.obj"
render toy_car "$SCENES/toy_car/ToyCar.gltf" --view "$SCENES/views.json:toy_car" --env "$SCENES/envmaps/studio_small_03_1k.hdr"
"$BIN/cutrace" bench --scenes-dir "$SCENES" --scene conference --ray-kind diffuse --accel "${ACCEL:-bvh}" \
  --device "$DEVICE" --out "$OUT/bench-diffuse-$DEVICE.jsonl" | grep -E "Mrays|FAIL|rror" || true
tail -n 6 "$REC"
