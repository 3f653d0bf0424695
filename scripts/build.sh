#!/usr/bin/env bash
# Installs the dependencies (if missing), configures and builds dsmloop into build/ (Release, -j2).
# Extra arguments are passed to `cmake --build` (for example: --target test_io).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
BUILD_DIR=${DSMLOOP_BUILD_DIR:-build}
JOBS=${DSMLOOP_JOBS:-2}
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
fi
# Builds are serialised on one machine-wide lock so that parallel shells do not fight for 2 cores.
flock /tmp/dsmloop-build.lock cmake --build "$BUILD_DIR" -j "$JOBS" "$@"
