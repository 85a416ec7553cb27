#!/usr/bin/env bash
# Unpacks the carried archives (.device/*.tar.xz: prebuilt binaries and the scenes) into DEST.
#   bench/device_unpack.sh SRC DEST
set -euo pipefail
mkdir -p "$2"
for f in "$1"/*.tar.xz; do tar xJf "$f" -C "$2"; done
ls "$2"
