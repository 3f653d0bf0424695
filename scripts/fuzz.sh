#!/usr/bin/env bash
# Fuzzes the input parsers with libFuzzer (clang, AddressSanitizer + leaks, UndefinedBehaviorSanitizer).
#
#   scripts/fuzz.sh [TARGET|all] [RUNS]     run TARGET (default all) for RUNS executions (default 1000000)
#   scripts/fuzz.sh merge [TARGET|all]      minimise what the runs found into the kept corpus fuzz/corpus/TARGET/
#   scripts/fuzz.sh list                    the targets
#
# Builds into build-fuzz/ (CC=clang CXX=clang++ -DDSMLOOP_FUZZ=ON, tests and benchmarks off, only the
# fuzz targets). A run starts from the kept corpus plus the seeds of fuzz/make_seeds.cpp and writes
# what it finds to build-fuzz/corpus/TARGET/; crashes, leaks, timeouts and out-of-memory inputs go to
# build-fuzz/artifacts/TARGET/. Environment:
#   FUZZ_SHARED_SEEDS=1   also seed from ../shared/data (when present). Those runs write to
#                         build-fuzz/corpus-shared/TARGET/, which `merge` never takes from: nothing
#                         derived from the shared data enters the repository.
#   FUZZ_JOBS=N           build jobs (default 2); the fuzzing itself always uses one process.
#   FUZZ_BUILD=0          do not build (use the binaries in build-fuzz/fuzz/ as they are).
#   FUZZ_ARGS="..."       extra libFuzzer arguments.
# Prints, per target: executions, seconds, executions per second, new corpus inputs and findings.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD=${DSMLOOP_FUZZ_BUILD_DIR:-build-fuzz}
# The zip target writes each input to a temporary file: in memory when /dev/shm is there.
if [ -z "${TMPDIR:-}" ] && [ -d /dev/shm ] && [ -w /dev/shm ]; then export TMPDIR=/dev/shm; fi
ALL="calib_yaml calib_kitti camera_txt traj_tum traj_euroc traj_kitti vocab zip config image map_file"

max_len() {  # bytes per input: room for every seed, small enough to keep executions fast
  case "$1" in
    camera_txt) echo 1024 ;;
    calib_kitti | vocab) echo 2048 ;;
    config) echo 8192 ;;
    *) echo 4096 ;;
  esac
}

build() {
  [ "${FUZZ_BUILD:-1}" = 0 ] && return 0
  if [ ! -f "$BUILD/CMakeCache.txt" ]; then
    CC=clang CXX=clang++ cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DDSMLOOP_FUZZ=ON -DDSMLOOP_BUILD_TESTS=OFF -DDSMLOOP_BUILD_BENCH=OFF >/dev/null
  fi
  local targets=(fuzz_make_seeds)
  for t in "$@"; do targets+=("fuzz_$t"); done
  flock /tmp/dsmloop-build.lock cmake --build "$BUILD" -j "${FUZZ_JOBS:-2}" --target "${targets[@]}"
}

seeds() {  # seed folders of target $1 (made fresh each time; never committed)
  local t=$1
  rm -rf "$BUILD/seeds" && "$BUILD/fuzz/fuzz_make_seeds" "$BUILD/seeds"
  mkdir -p "$BUILD/seeds/$t"
  if [ "${FUZZ_SHARED_SEEDS:-0}" = 1 ] && [ -d ../shared/data ]; then
    local d="$BUILD/seeds-shared/$t" s=../shared/data
    rm -rf "$d" && mkdir -p "$d"
    case "$t" in
      calib_yaml) find "$s" -name sensor.yaml -path '*cam*' -exec sh -c 'cp "$1" "$2/$(echo "$1" | tr / _)"' _ {} "$d" \; ;;
      calib_kitti) find "$s" -name calib.txt -exec sh -c 'cp "$1" "$2/$(echo "$1" | tr / _)"' _ {} "$d" \; ;;
      traj_tum) find "$s/reference" -name '*.txt' ! -name 'KITTI*' -exec sh -c 'head -c 4096 "$1" > "$2/$(basename "$1")"' _ {} "$d" \; ;;
      traj_euroc) find "$s" -name data.csv -path '*groundtruth*' -exec sh -c 'head -c 4096 "$1" > "$2/$(echo "$1" | tr / _)"' _ {} "$d" \; ;;
      traj_kitti) find "$s" \( -name 'KITTI_00_*.txt' -o -name poses.txt \) ! -name '*times*' \
                    -exec sh -c 'head -c 4096 "$1" > "$2/$(basename "$1")"' _ {} "$d" \; ;;
    esac
  fi
}

run() {  # run target $1 for $2 executions
  local t=$1 runs=$2 out="$BUILD/corpus/$t" extra=()
  seeds "$t"
  if [ "${FUZZ_SHARED_SEEDS:-0}" = 1 ] && [ -d "$BUILD/seeds-shared/$t" ]; then
    out="$BUILD/corpus-shared/$t"
    extra=("$BUILD/seeds-shared/$t")
  fi
  local art="$BUILD/artifacts/$t" log="$BUILD/logs/$t.log"
  mkdir -p "$out" "$art" "$BUILD/logs" "fuzz/corpus/$t"
  local before stamp="$BUILD/logs/$t.start"
  before=$(find "$out" -type f | wc -l)
  touch "$stamp"  # findings are the artifacts written by this run
  local dict=()
  [ -f "fuzz/dict/$t.dict" ] && dict=(-dict="fuzz/dict/$t.dict")
  echo "== $t: $runs runs (log $log)"
  local start=$SECONDS rc=0
  # -timeout: seconds per input before it counts as a hang; -rss_limit_mb: the whole process;
  # -malloc_limit_mb: one allocation (a few KB of input must not ask for a GiB).
  "$BUILD/fuzz/fuzz_$t" -runs="$runs" -max_len="$(max_len "$t")" -timeout=10 -rss_limit_mb=2048 \
    -malloc_limit_mb=1024 -detect_leaks=1 -print_final_stats=1 -artifact_prefix="$art/" "${dict[@]}" \
    ${FUZZ_ARGS:-} "$out" "fuzz/corpus/$t" "$BUILD/seeds/$t" "${extra[@]}" >"$log" 2>&1 || rc=$?
  local secs=$((SECONDS - start)) execs new findings
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  execs=${execs:-0}
  new=$(( $(find "$out" -type f | wc -l) - before ))
  findings=$(find "$art" -type f -newer "$stamp" \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \
    -o -name 'slow-unit-*' \) | wc -l)
  printf '%-12s executions %10s  seconds %6s  exec/s %7s  new inputs %4s  findings %s (exit %s)\n' "$t" "$execs" \
    "$secs" "$((execs / (secs > 0 ? secs : 1)))" "$new" "$findings" "$rc"
  if [ "$rc" != 0 ]; then
    grep -m1 -E 'ERROR: |SUMMARY: |Assertion|runtime error' "$log" || true
    find "$art" -type f -newer "$stamp" -printf '%f\n'
  fi
  return "$rc"
}

merge() {  # minimise the found inputs of $1 into fuzz/corpus/$1 (files named regression-* always stay)
  local t=$1 kept="fuzz/corpus/$t" tmp="$BUILD/merge/$t"
  rm -rf "$tmp" && mkdir -p "$tmp" "$BUILD/corpus/$t" "$kept"
  seeds "$t"
  "$BUILD/fuzz/fuzz_$t" -merge=1 -max_len="$(max_len "$t")" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 \
    "$tmp" "$kept" "$BUILD/seeds/$t" "$BUILD/corpus/$t" >"$BUILD/logs/$t.merge.log" 2>&1
  find "$kept" -type f ! -name 'regression-*' -delete
  for r in "$kept"/regression-*; do  # a regression input is kept once, under its own name
    [ -f "$r" ] && rm -f "$tmp/$(sha1sum "$r" | cut -d' ' -f1)"
  done
  cp "$tmp"/* "$kept"/ 2>/dev/null || true
  printf '%-12s kept corpus: %s files, %s bytes\n' "$t" "$(find "$kept" -type f | wc -l)" \
    "$(cat "$kept"/* | wc -c)"
}

cmd=${1:-all}
case "$cmd" in
  list) for t in $ALL; do echo "$t"; done ;;
  merge)
    sel=${2:-all}
    [ "$sel" = all ] && sel=$ALL
    # shellcheck disable=SC2086
    build $sel
    for t in $sel; do merge "$t"; done
    ;;
  *)
    sel=$cmd runs=${2:-1000000}
    [ "$sel" = all ] && sel=$ALL
    for t in $sel; do
      case " $ALL " in *" $t "*) ;; *) echo "unknown target '$t' (scripts/fuzz.sh list)" >&2; exit 2 ;; esac
    done
    # shellcheck disable=SC2086
    build $sel
    status=0
    for t in $sel; do run "$t" "$runs" || status=1; done
    exit $status
    ;;
esac
