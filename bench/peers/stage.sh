#!/usr/bin/env bash
# Stages the folder bench/peer_session.sh runs from, for a machine without Debian's Embree: the
# Embree peer (built here against the system's libembree-dev), cutrace, and every shared library
# they need beyond glibc (libembree3, libtbb, libtbbmalloc, libstdc++, libgcc_s) in DEST/lib.
# libembree3 (42 MiB, every ISA's kernels) is stored gzip-compressed; peer_session.sh unpacks it.
#
#   bench/peers/stage.sh DEST [CUTRACE_BINARY]
#     CUTRACE_BINARY   the cutrace to carry (default: build/cutrace; build it with CUDA for a GPU machine)
#     PEER_BUILD_DIR   where the peer is built (default: build-embree-peer, made CPU-only with tests off;
#                      an existing build folder is reused with -DCUTRACE_PEERS=ON added)
#     JOBS             build parallelism (default: 1)
set -euo pipefail
cd "$(dirname "$0")/../.."
[ $# -ge 1 ] || { echo "usage: bench/peers/stage.sh DEST [CUTRACE_BINARY]" >&2; exit 2; }
DEST=$1
CUTRACE_BIN=${2:-build/cutrace}
BUILD=${PEER_BUILD_DIR:-build-embree-peer}
LIMIT_MIB=${STAGE_LIMIT_MIB:-50}

die() { echo "stage.sh: error: $*" >&2; exit 1; }
[ -f /usr/include/embree3/rtcore.h ] || die "Embree 3 headers not found: apt-get install libembree-dev (or CUTRACE_PEERS=1 scripts/install.sh)"
[ -x "$CUTRACE_BIN" ] || die "no cutrace binary at $CUTRACE_BIN (build it first, or pass its path)"

echo "== building embree_peer in $BUILD"
if [ ! -f "$BUILD/CMakeCache.txt" ]; then
  cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCUTRACE_CUDA=OFF -DCUTRACE_PEERS=ON -DCUTRACE_TESTS=OFF >/dev/null
elif ! grep -q '^CUTRACE_PEERS:BOOL=ON' "$BUILD/CMakeCache.txt"; then
  cmake -S . -B "$BUILD" -DCUTRACE_PEERS=ON >/dev/null  # an existing build folder: only switch the peers on
fi
cmake --build "$BUILD" -j"${JOBS:-1}" --target embree_peer

echo "== staging into $DEST"
rm -rf "$DEST"
mkdir -p "$DEST/lib"
cp "$BUILD/bench/peers/embree_peer" "$CUTRACE_BIN" "$DEST/"
cp bench/peer_session.sh "$DEST/"
strip --strip-unneeded "$DEST/embree_peer" "$DEST/cutrace"

# every library the loader resolves for the peer (libembree3 brings libtbb), except glibc's own
is_glibc() { case "$1" in libc.so.*|libm.so.*|libpthread.so.*|libdl.so.*|librt.so.*|ld-linux*|linux-vdso*) return 0;; esac; return 1; }
ldd "$BUILD/bench/peers/embree_peer" | grep -q "not found" && die "embree_peer has unresolved libraries: $(ldd "$BUILD/bench/peers/embree_peer" | grep 'not found')"
while read -r name _ path _; do
  is_glibc "$name" && continue
  [ -f "$path" ] || continue
  cp -L "$path" "$DEST/lib/$name"
done < <(ldd "$BUILD/bench/peers/embree_peer")
# TBB loads its scalable allocator at run time when present: carry it so both hosts run alike
tbbmalloc=$(ldconfig -p | awk '/libtbbmalloc\.so\.2 .*x86-64/ {print $NF; exit}')
[ -n "$tbbmalloc" ] && cp -L "$tbbmalloc" "$DEST/lib/"
[ -f "$DEST/lib/libembree3.so.3" ] || die "libembree3.so.3 was not among the peer's libraries"
gzip -9 "$DEST/lib/libembree3.so.3"

embree_version=$(dpkg-query -W -f '${Version}' libembree3-3 2>/dev/null || echo unknown)
{
  echo "staged $(date -u +%Y-%m-%dT%H:%M:%SZ) from commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
  echo "embree (Debian libembree3-3) $embree_version; tbb $(dpkg-query -W -f '${Version}' libtbb12 2>/dev/null || echo unknown)"
  echo "glibc here: $(ldd --version | head -1)"
  echo "cutrace: $CUTRACE_BIN ($(grep -q 'built without CUDA' "$DEST/cutrace" && echo 'CPU only' || echo 'with CUDA'))"
  echo
  (cd "$DEST" && find . -type f ! -name MANIFEST.txt | sort | xargs sha256sum)
} > "$DEST/MANIFEST.txt"

grep -q 'built without CUDA' "$DEST/cutrace" && echo "stage.sh: note: $CUTRACE_BIN is CPU-only; peer_session.sh then skips the CUDA run"
ls -l "$DEST" "$DEST/lib"
bytes=$(du -sb "$DEST" | cut -f1)
mib=$((bytes / 1048576))
echo "staged $DEST: $bytes bytes ($mib MiB)"
[ "$mib" -lt "$LIMIT_MIB" ] || die "$DEST is $mib MiB, over the ${LIMIT_MIB} MiB budget"
echo "run there:  $DEST/peer_session.sh $DEST SCENES_DIR OUT_DIR"
