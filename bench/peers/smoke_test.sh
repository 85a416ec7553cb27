#!/usr/bin/env bash
# The peer flow at toy size (CTest `peers` when configured with -DCUTRACE_PEERS=ON): cutrace bench
# --save-rays on the teapot, then embree_peer on every saved rays file against cutrace's answers.
#   bench/peers/smoke_test.sh CUTRACE EMBREE_PEER SCENES_DIR
set -euo pipefail
CUTRACE=$1 PEER=$2 SCENES=$3
WORK=$(mktemp -d "${TMPDIR:-/tmp}/cutrace-peer-smoke.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
"$CUTRACE" bench --scenes-dir "$SCENES" --scene teapot --device cpu --threads 2 --accel bvh \
  --ray-kind primary,shadow,ao,diffuse --width 64 --height 48 --runs 1 --validate 200 \
  --save-rays "$WORK/rays" --out "$WORK/cutrace.jsonl"
for k in primary shadow ao diffuse; do
  case $k in shadow|ao) ext=occ ;; *) ext=hits ;; esac
  "$PEER" "$SCENES/teapot.ply" --rays "$WORK/rays/teapot-$k.rays" --reference "$WORK/rays/teapot-$k-bvh.$ext" \
    --threads 2 --runs 1 --warmup 0 --width 64 --height 48 --results "$WORK/embree.jsonl" --out "$WORK/embree-$k.$ext"
  cmp -s "$WORK/embree-$k.$ext" "$WORK/rays/teapot-$k-bvh.$ext" && echo "teapot $k: Embree's answers are byte-identical to cutrace's"
done
records=$(wc -l < "$WORK/embree.jsonl")
[ "$records" -eq 32 ] || { echo "expected 32 records (4 kinds x 2 qualities x 4 APIs), got $records"; exit 1; }
! grep -q '"validation":"FAILED"' "$WORK/embree.jsonl" || { echo "a peer record failed validation"; exit 1; }
echo "peer smoke test: $records records, all validated"
