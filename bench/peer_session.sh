#!/usr/bin/env bash
# cutrace beside Embree on the same CPU cores and exactly the same rays:
#   1. cutrace bench --device cpu --save-rays: the standard views' rays (primary, shadow, ao,
#      diffuse), cutrace's CPU figures and its answers to every ray;
#   2. embree_peer on each saved rays file: Embree's figures, its answers checked against cutrace's;
#   3. where a GPU is usable and cutrace has CUDA: cutrace bench --device cuda on the same views,
#      its rays compared byte for byte with the CPU run's (the "same rays" of the peers plot).
#   cutrace's CPU queries use its default traversal of bvh, the 8-wide SIMD BVH (CPU_TRAVERSAL=auto:
#   the widest instruction set the CPU runs); SCALAR=1 also measures the scalar reference traversal
#   on the same rays (cutrace-cpu-scalar.jsonl), for the before/after table of bench/report.py.
# Result files in OUT (at most five): cutrace-cpu.jsonl, cutrace-cpu-scalar.jsonl, embree-cpu.jsonl,
# cutrace-cuda.jsonl, session.log. Copy the .jsonl files to bench/results/ and run bench/report.py.
#
#   bench/peer_session.sh BIN_DIR SCENES_DIR OUT_DIR [COMMIT]
#     BIN_DIR     the folder bench/peers/stage.sh made: cutrace, embree_peer, lib/
#     SCENES_DIR  views.json and the meshes (../shared/scenes)
#   Environment (defaults): THREADS=16 WIDTH=1920 HEIGHT=1080 VIEWS=conference,dragon
#     KINDS=primary,shadow,ao,diffuse ACCEL=bvh RUNS=10 PEER_APIS=1,8,16,1M PEER_QUALITIES=high,medium
#     PEER_ROBUST=on CUDA=auto|on|off WORK=<temporary folder for the rays> KEEP_RAYS=0
#     CPU_TRAVERSAL=auto|avx2|portable SCALAR=0
set -uo pipefail
if [ $# -lt 3 ]; then
  sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
[ -d "$1" ] || { echo "peer_session: error: BIN_DIR $1 is not a folder (stage it with bench/peers/stage.sh DEST)" >&2; exit 1; }
[ -d "$2" ] || { echo "peer_session: error: SCENES_DIR $2 is not a folder (views.json and the meshes)" >&2; exit 1; }
BIN=$(cd "$1" && pwd)
SCENES=$(cd "$2" && pwd)
OUT=$3
COMMIT=${4:-}
THREADS=${THREADS:-16} WIDTH=${WIDTH:-1920} HEIGHT=${HEIGHT:-1080}
VIEWS=${VIEWS:-conference,dragon} KINDS=${KINDS:-primary,shadow,ao,diffuse} ACCEL=${ACCEL:-bvh} RUNS=${RUNS:-10}
PEER_APIS=${PEER_APIS:-1,8,16,1M} PEER_QUALITIES=${PEER_QUALITIES:-high,medium} PEER_ROBUST=${PEER_ROBUST:-on}
CUDA=${CUDA:-auto} CPU_TRAVERSAL=${CPU_TRAVERSAL:-auto} SCALAR=${SCALAR:-0}

mkdir -p "$OUT" || { echo "peer_session: error: cannot create $OUT" >&2; exit 1; }
OUT=$(cd "$OUT" && pwd)
LOG=$OUT/session.log
: > "$LOG"
say() { echo "$*" | tee -a "$LOG"; }
die() { say "peer_session: error: $*"; exit 1; }
run() {  # prints the command, runs it with its output in the log; returns its exit code
  say "+ $*"
  "$@" 2>&1 | tee -a "$LOG"
  return "${PIPESTATUS[0]}"
}

say "== peer session $(date -u +%Y-%m-%dT%H:%M:%SZ) on $(uname -n)"
say "binaries: $BIN   scenes: $SCENES   out: $OUT"
say "threads $THREADS, ${WIDTH}x$HEIGHT, views $VIEWS, kinds $KINDS, accel $ACCEL, runs $RUNS, CPU traversal $CPU_TRAVERSAL (scalar reference too: $SCALAR)"
say "CPU flags: $(grep -m1 '^flags' /proc/cpuinfo | grep -o -w 'avx2\|fma\|avx512f\|avx512vl' | sort -u | tr '\n' ' ')"
say "CPU: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2-) ; $(nproc) hardware threads available ; $(ldd --version 2>&1 | head -1)"
[ -f "$BIN/MANIFEST.txt" ] && sed 's/^/  manifest: /' "$BIN/MANIFEST.txt" | head -4 | tee -a "$LOG"
[ "$(nproc)" -ge "$THREADS" ] || say "peer_session: warning: only $(nproc) hardware threads for THREADS=$THREADS"

# ---- check everything before the long runs
for f in cutrace embree_peer; do [ -x "$BIN/$f" ] || die "$BIN/$f is missing or not executable (stage the folder with bench/peers/stage.sh)"; done
[ -f "$SCENES/views.json" ] || die "$SCENES/views.json not found (SCENES_DIR must hold views.json and the meshes)"
mesh_of() {  # the mesh a view names in views.json
  if command -v python3 >/dev/null 2>&1; then
    python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]]["mesh"])' "$SCENES/views.json" "$1" 2>/dev/null
  else
    sed -n "s/.*\"$1\": *{ *\"mesh\": *\"\([^\"]*\)\".*/\1/p" "$SCENES/views.json"
  fi
}
IFS=, read -r -a view_list <<< "$VIEWS"
IFS=, read -r -a kind_list <<< "$KINDS"
declare -A MESH
for v in "${view_list[@]}"; do
  m=$(mesh_of "$v")
  [ -n "$m" ] || die "no view '$v' in $SCENES/views.json"
  [ -f "$SCENES/$m" ] || die "view $v: mesh $SCENES/$m not found"
  MESH[$v]=$SCENES/$m
done

WORK=${WORK:-$(mktemp -d "${TMPDIR:-/tmp}/cutrace-peers.XXXXXX")}
mkdir -p "$WORK/rays" "$WORK/lib" || die "cannot create $WORK"
cleanup() { [ "${KEEP_RAYS:-0}" = 1 ] && say "rays kept in $WORK" || rm -rf "$WORK"; }
trap cleanup EXIT
say "rays and answers go to $WORK (set KEEP_RAYS=1 to keep them); free there: $(df -h "$WORK" | awk 'NR==2 {print $4}')"

# ---- the peer's libraries: the carried ones (libembree3 unpacked once), then the system's
if [ -f "$BIN/lib/libembree3.so.3.gz" ] && [ ! -f "$BIN/lib/libembree3.so.3" ]; then
  gzip -dc "$BIN/lib/libembree3.so.3.gz" > "$WORK/lib/libembree3.so.3" || die "cannot unpack $BIN/lib/libembree3.so.3.gz"
fi
export LD_LIBRARY_PATH=$WORK/lib:$BIN/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
say "libraries the peer resolves:"
ldd "$BIN/embree_peer" 2>&1 | tee -a "$LOG"
ldd "$BIN/embree_peer" 2>&1 | grep -q "not found" && die "embree_peer cannot find some libraries (above); re-stage with bench/peers/stage.sh"
"$BIN/embree_peer" --help >/dev/null 2>&1 || die "embree_peer does not start (glibc older than the build host's?): $("$BIN/embree_peer" --help 2>&1 | head -3)"

commit_arg=()
[ -n "$COMMIT" ] && commit_arg=(--commit "$COMMIT")
status=0

# ---- 1. cutrace on the CPU, saving the rays and its answers
say "== 1. cutrace bench on the CPU ($THREADS threads), saving the rays"
if [ "$SCALAR" = 1 ]; then
  run "$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "$VIEWS" --ray-kind "$KINDS" --accel "$ACCEL" --device cpu \
      --threads "$THREADS" --width "$WIDTH" --height "$HEIGHT" --runs "$RUNS" --cpu-traversal scalar \
      --out "$OUT/cutrace-cpu-scalar.jsonl" "${commit_arg[@]}"
  rc=$?
  [ $rc = 0 ] || { say "peer_session: WARNING: cutrace bench with the scalar traversal exited $rc"; status=$((status ? status : rc)); }
fi
run "$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "$VIEWS" --ray-kind "$KINDS" --accel "$ACCEL" --device cpu \
    --threads "$THREADS" --width "$WIDTH" --height "$HEIGHT" --runs "$RUNS" --save-rays "$WORK/rays" \
    --cpu-traversal "$CPU_TRAVERSAL" --out "$OUT/cutrace-cpu.jsonl" "${commit_arg[@]}"
rc=$?
case $rc in
  0) ;;
  4) say "peer_session: WARNING: a cutrace record failed validation against brute force (see above); continuing"; status=4 ;;
  *) die "cutrace bench failed (exit $rc)" ;;
esac

# ---- 2. Embree on the same rays, checked against cutrace's answers
say "== 2. Embree on the same rays ($THREADS threads; builds $PEER_QUALITIES; queries $PEER_APIS; robust $PEER_ROBUST)"
: > "$OUT/embree-cpu.jsonl"
accel_first=${ACCEL%%,*}
for v in "${view_list[@]}"; do
  for k in "${kind_list[@]}"; do
    case $k in shadow|ao) ext=occ ;; *) ext=hits ;; esac
    rays=$WORK/rays/$v-$k.rays ref=$WORK/rays/$v-$k-$accel_first.$ext
    [ -f "$rays" ] && [ -f "$ref" ] || { say "peer_session: error: $rays or $ref missing (step 1 failed?)"; status=1; continue; }
    run "$BIN/embree_peer" "${MESH[$v]}" --rays "$rays" --reference "$ref" --scene-name "$v" --kind "$k" \
        --threads "$THREADS" --width "$WIDTH" --height "$HEIGHT" --runs "$RUNS" --api "$PEER_APIS" \
        --quality "$PEER_QUALITIES" --robust "$PEER_ROBUST" --results "$OUT/embree-cpu.jsonl" "${commit_arg[@]}"
    rc=$?
    case $rc in
      0) ;;
      4) say "peer_session: WARNING: Embree disagrees with cutrace on $v $k beyond the tolerance (see above)"; status=4 ;;
      *) say "peer_session: error: embree_peer failed on $v $k (exit $rc)"; status=1 ;;
    esac
  done
done

# ---- 3. cutrace on the GPU, same views: the same rays, byte for byte
gpu_ok=0
if [ "$CUDA" != off ]; then
  if grep -q 'built without CUDA' "$BIN/cutrace"; then
    say "== 3. skipped: this cutrace was built without CUDA"
  elif command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
    gpu_ok=1
  else
    say "== 3. skipped: no usable GPU (nvidia-smi)"
  fi
  [ "$CUDA" = on ] && [ $gpu_ok = 0 ] && { say "peer_session: error: CUDA=on but no GPU run is possible"; status=1; }
fi
if [ $gpu_ok = 1 ]; then
  say "== 3. cutrace bench on the GPU, same views"
  nvidia-smi --query-gpu=name,clocks.sm,clocks.mem,temperature.gpu,power.draw --format=csv 2>&1 | tee -a "$LOG"
  mkdir -p "$WORK/rays-cuda"
  run "$BIN/cutrace" bench --scenes-dir "$SCENES" --scene "$VIEWS" --ray-kind "$KINDS" --accel "$ACCEL" --device cuda \
      --width "$WIDTH" --height "$HEIGHT" --runs "$RUNS" --save-rays "$WORK/rays-cuda" \
      --out "$OUT/cutrace-cuda.jsonl" "${commit_arg[@]}"
  rc=$?
  [ $rc = 0 ] || { say "peer_session: WARNING: cutrace bench on CUDA exited $rc"; status=$((status ? status : rc)); }
  for f in "$WORK"/rays/*.rays "$WORK"/rays/*-"$accel_first".*; do
    [ -f "$f" ] || continue
    g=$WORK/rays-cuda/$(basename "$f")
    if cmp -s "$f" "$g"; then say "same bytes on CPU and GPU: $(basename "$f")"
    else say "DIFFERENT on CPU and GPU: $(basename "$f")"; fi
  done
fi

say "== results"
ls -l "$OUT" | tee -a "$LOG"
say "copy to the repository as bench/results/<card>-<commit>-peers-*.jsonl, then: python3 bench/report.py"
say "peer session finished with status $status"
exit $status
