#!/usr/bin/env bash
# Builds everything and runs the whole test suite (ctest). Tests that need ../shared/data skip,
# with a printed reason, when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
BUILD_DIR=${DSMLOOP_BUILD_DIR:-build}
cd "$BUILD_DIR"
ctest --output-on-failure -j 2 "$@"
