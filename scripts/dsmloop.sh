#!/usr/bin/env bash
# Builds dsmloop (installing what is missing) and runs it. With no arguments it runs the
# built-in demo; otherwise the arguments are a dsmloop command line, e.g.
#   scripts/dsmloop.sh run ../shared/data/desk_checkerboard --out out/desk
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh --target dsmloop_app >&2
BUILD_DIR=${DSMLOOP_BUILD_DIR:-build}
if [ $# -eq 0 ]; then set -- demo; fi
exec "$BUILD_DIR/bin/dsmloop" "$@"
