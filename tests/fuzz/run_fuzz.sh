#!/usr/bin/env bash
# Loader fuzzing, a short run (docs/fuzzing.md): configures and builds the libFuzzer harnesses in
# build-fuzz (clang, ASan + UBSan), replays every regression input, then runs each harness for
# SECONDS (default 20; all four at once) over the committed seeds, the regression inputs and seeds
# made from the shared scenes. Fails on any crash, leak, sanitizer report, timeout or failed check;
# the input that caused it is kept and its path printed.
#   tests/fuzz/run_fuzz.sh [SECONDS]
#   CUTRACE_SCENES=/path/to/scenes     where the shared scenes are (default: ../shared/scenes)
#   CUTRACE_FUZZ_BUILD_DIR=build-x     the build folder (default: build-fuzz)
#   CUTRACE_FUZZ_JOBS=N                compile jobs (default: all cores)
set -euo pipefail
cd "$(dirname "$0")/../.."
SECS=${1:-20}
BUILD_DIR=${CUTRACE_FUZZ_BUILD_DIR:-build-fuzz}
SCENES=${CUTRACE_SCENES:-../shared/scenes}
LOADERS=(obj ply gltf scene_json)

fail() { echo "run_fuzz: $*" >&2; exit 1; }
command -v clang >/dev/null && command -v clang++ >/dev/null ||
  fail "clang not found (scripts/install.sh installs clang and libclang-rt-14-dev)"
probe=$(mktemp -d)
echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' > "$probe/p.cpp"
clang++ -fsanitize=fuzzer,address,undefined "$probe/p.cpp" -o "$probe/p" 2>"$probe/log" ||
  { cat "$probe/log" >&2; rm -rf "$probe"; fail "clang cannot link libFuzzer with ASan/UBSan (install libclang-rt-14-dev)"; }
rm -rf "$probe"

if [ ! -f "$BUILD_DIR/build.ninja" ] && [ ! -f "$BUILD_DIR/Makefile" ]; then
  GEN=(); command -v ninja >/dev/null && GEN=(-G Ninja)
  CC=clang CXX=clang++ cmake -S . -B "$BUILD_DIR" "${GEN[@]}" -DCUTRACE_FUZZ=ON -DCUTRACE_CUDA=OFF \
    -DCUTRACE_PYTHON=OFF -DCUTRACE_TESTS=OFF >/dev/null
fi
cmake --build "$BUILD_DIR" --target cutrace_fuzzers -j"${CUTRACE_FUZZ_JOBS:-$(nproc)}"
BIN="$BUILD_DIR/tests/fuzz"

WORK=$(mktemp -d "${TMPDIR:-/tmp}/cutrace-fuzz-run.XXXXXX")
keep=0
trap '[ "$keep" = 1 ] || rm -rf "$WORK"' EXIT
if [ -d "$SCENES" ]; then
  python3 tests/fuzz/make_seeds.py "$SCENES" "$WORK/seeds"
else
  echo "run_fuzz: no shared scenes at $SCENES: committed seeds only"
  mkdir -p "$WORK/seeds/assets"
fi
export CUTRACE_FUZZ_ASSETS="$WORK/seeds/assets"
mkdir -p "$WORK/tmp"
export TMPDIR="$WORK/tmp"  # the harnesses' scene folders: removed with $WORK, even after a crash
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}
# inputs up to 256 KiB: deep JSON nesting and large GLB chunks need room (libFuzzer's default is 4 KiB)
OPTS=(-timeout=10 -rss_limit_mb=2048 -max_len=262144)

# every regression input once (each must load or be rejected with cutrace::Error)
for l in "${LOADERS[@]}"; do
  inputs=()
  for f in tests/fuzz/regressions/"$l"/*; do [ -f "$f" ] && inputs+=("$f"); done
  [ ${#inputs[@]} -gt 0 ] || continue
  "$BIN/fuzz_$l" "${OPTS[@]}" "${inputs[@]}" >"$WORK/replay-$l.log" 2>&1 ||
    { keep=1; tail -n 40 "$WORK/replay-$l.log" >&2; fail "fuzz_$l fails on a regression input (log: $WORK/replay-$l.log)"; }
done
echo "run_fuzz: regression inputs replayed"

# the four harnesses at once, SECS seconds each
pids=()
for l in "${LOADERS[@]}"; do
  mkdir -p "$WORK/corpus-$l" "$WORK/seeds/$l"
  dirs=("$WORK/corpus-$l" "$WORK/seeds/$l")  # new inputs go to the first
  for d in tests/fuzz/seeds/"$l" tests/fuzz/regressions/"$l"; do [ -d "$d" ] && dirs+=("$d"); done
  "$BIN/fuzz_$l" "${OPTS[@]}" -max_total_time="$SECS" -print_final_stats=1 -dict="tests/fuzz/dict/$l.dict" \
    -artifact_prefix="$WORK/$l-" "${dirs[@]}" >"$WORK/$l.log" 2>&1 &
  pids+=($!)
done
status=0
for i in "${!LOADERS[@]}"; do
  l=${LOADERS[$i]}
  if wait "${pids[$i]}"; then
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$WORK/$l.log")
    cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "$WORK/$l.log" | tail -n 1)
    echo "run_fuzz: fuzz_$l: ${runs:-?} inputs in ${SECS} s, ${cov:-no coverage line}, no crash"
  else
    status=1; keep=1
    tail -n 40 "$WORK/$l.log" >&2
    echo "run_fuzz: fuzz_$l FAILED: log $WORK/$l.log, input: $(ls "$WORK/$l-"* 2>/dev/null | tr '\n' ' ')" >&2
  fi
done
[ "$status" = 0 ] || fail "a harness found a crash: add the input under tests/fuzz/regressions/<loader>/ and fix the loader"
