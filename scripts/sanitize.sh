#!/usr/bin/env bash
# Builds dsmloop with a sanitizer into its own build directory and runs tests there.
#
#   scripts/sanitize.sh asan [ctest args]   AddressSanitizer + UndefinedBehaviorSanitizer (and
#                                           LeakSanitizer): the whole test suite, build-asan/
#   scripts/sanitize.sh tsan [ctest args]   ThreadSanitizer: the tests that run threads of ours
#                                           (TSAN_TESTS below), build-tsan/
#
# Extra arguments go to ctest after the script's own (a later -R or -j wins), for example
# `scripts/sanitize.sh asan -R Pipeline`. Any sanitizer report ends the process that made it
# (halt_on_error, abort_on_error), so it fails the test; the command-line tests run the
# sanitized bin/dsmloop of the same build directory (DSMLOOP_BINARY), whose abort fails them
# through its exit status. Environment: DSMLOOP_JOBS (build and ctest parallelism, 2),
# DSMLOOP_SAN_TIMEOUT (ctest timeout of each test in seconds: 3000 for asan, 6000 for tsan).
# docs/reliability.md ("Sanitizers") has the figures of the last clean run.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
MODE=${1:-}
if [ $# -gt 0 ]; then shift; fi
JOBS=${DSMLOOP_JOBS:-2}

# The threaded tests: the frame reader thread (FrameStream), the keyframe database's concurrent
# reader and writer, the mapping thread's hand-off and hooks, the threaded pipeline (mapping
# thread, with and without the loop closer's thread), `dsmloop run` itself (threaded, loops on,
# interrupted by SIGINT/SIGTERM, failing writes: RunFaults), the viewer's server and `dsmloop run
# --view` (its encoder thread, snapshots in the mapping thread, the server's threads). TBB's parallel loops run in the
# calling thread here (see below).
TSAN_TESTS='^(FrameStream\.|KeyframeDatabase\.ConcurrentWriterAndReader|KeyframeHandoff\.|SystemHooks\.|Pipeline\.SlowMapper|LoopPipeline\.Threaded|RunFaults\.|ViewServer\.|ViewCli\.(ServesUntilCtrlC|LiveRunInABrowser)|MapCli\.)'

case "$MODE" in
  asan)
    FLAGS="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined"
    TIMEOUT=${DSMLOOP_SAN_TIMEOUT:-3000}
    SELECT=()
    TARGETS=()
    RUNNER=()
    ;;
  tsan)
    FLAGS="-fsanitize=thread -fno-omit-frame-pointer"
    TIMEOUT=${DSMLOOP_SAN_TIMEOUT:-6000}
    SELECT=(-R "$TSAN_TESTS")
    TARGETS=(--target test_io test_place test_system test_app test_view)  # the programs of TSAN_TESTS
    # TBB is not instrumented: TSan does not see the hand-offs inside libtbb (a task spawned to a
    # worker, the join), so every parallel loop with a worker thread is reported as a race on
    # TBB's own partitioner state. On one CPU TBB makes no worker threads (its default concurrency
    # follows the affinity mask) and runs each loop in the calling thread; our own threads (frame
    # reader, mapping thread, loop closer) still run, interleaved on that CPU, and are checked.
    cpu=$(sed -n 's/^Cpus_allowed_list:[[:space:]]*\([0-9]*\).*/\1/p' /proc/self/status)
    RUNNER=(taskset -c "${cpu:-0}")
    ;;
  *)
    echo "usage: scripts/sanitize.sh asan|tsan [ctest args]" >&2
    exit 2
    ;;
esac
BUILD_DIR=${DSMLOOP_SAN_BUILD_DIR:-build-$MODE}

bash scripts/install_deps.sh
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  # -O2 -g, as the Release build (with NDEBUG), so that the code checked is the code shipped: at
  # -O1 Eigen's small fixed-size functions are not inlined and the suite took 3.7 h on 2 cores
  # (the pipeline tests 15-30x slower than unsanitized); stack traces stay usable with the frame
  # pointers kept.
  CXX=g++ cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g -DNDEBUG" \
    -DCMAKE_CXX_FLAGS="$FLAGS" -DCMAKE_EXE_LINKER_FLAGS="$FLAGS" \
    -DDSMLOOP_BUILD_BENCH=OFF -DDSMLOOP_TEST_TIMEOUT="$TIMEOUT"
else
  cmake "$BUILD_DIR" -DDSMLOOP_TEST_TIMEOUT="$TIMEOUT" >/dev/null
fi

export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=1:check_initialization_order=1:strict_init_order=1:print_summary=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:abort_on_error=1:report_error_type=1"
export LSAN_OPTIONS="suppressions=$ROOT/scripts/lsan.supp:print_suppressions=1"
# OpenCV tries every video backend on a file no other backend opens (a test's "bad.mp4"), gphoto2
# too, which probes for USB cameras and leaks libusb's device lists (docs/reliability.md).
export OPENCV_VIDEOIO_PRIORITY_GPHOTO2=0
export TSAN_OPTIONS="halt_on_error=1:abort_on_error=1:second_deadlock_stack=1:history_size=4:suppressions=$ROOT/scripts/tsan.supp:print_suppressions=1"

# The build runs gtest_discover_tests (the test programs list their tests), hence the options
# above are set before it. Builds are serialised on the machine-wide lock (scripts/build.sh).
flock /tmp/dsmloop-build.lock cmake --build "$BUILD_DIR" -j "$JOBS" "${TARGETS[@]}"

cd "$BUILD_DIR"
start=$(date +%s)
status=0
"${RUNNER[@]}" ctest --output-on-failure -j "$JOBS" "${SELECT[@]}" "$@" || status=$?
echo "sanitize.sh $MODE: ctest exit $status after $(( $(date +%s) - start )) s at commit $(git -C "$ROOT" rev-parse --short HEAD)$(git -C "$ROOT" diff --quiet HEAD || echo ' (with local changes)')"
exit $status
