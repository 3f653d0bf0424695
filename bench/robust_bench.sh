#!/usr/bin/env bash
# Robust models side by side (issue 19): `--robust huber` (today's default) against `--robust
# tdist` (DSM's Student's t, tracker and BA), on every sequence at hand, written as one table.
#   bench/robust_bench.sh [OUT_DIR] [MODE: det|threaded] [RUNS] [-- extra dsmloop run args]
# Sequences: the shared real ones (KITTI 00 frames 0-199 and the desk, forwards and backwards;
# skipped when ../shared/data is absent) and rendered ones (room circle seeds 1-3, corridor laps
# seeds 1-2, 400 frames each). APE: RMSE after Sim(3) alignment over all frames and over the
# keyframes (`dsmloop eval --align sim3`, evo_ape -as). The breadth check over the EuRoC-driven
# renders is ../shared/tools/breadth_euroc_room.sh OUT -- --robust tdist.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench_robust}
MODE=${2:-det}
RUNS=${3:-1}
shift $(( $# < 3 ? $# : 3 )) || true
[ "${1:-}" = "--" ] && shift
BIN=${DSMLOOP_BIN:-build/bin/dsmloop}
DATA=../shared/data
[ -x "$BIN" ] || { echo "robust_bench: no $BIN: build first" >&2; exit 2; }
mkdir -p "$OUT"
CFG="$OUT/mode.yaml"
if [ "$MODE" = det ]; then printf 'system:\n  mapping_thread: false\n' > "$CFG"; else printf 'system:\n  mapping_thread: true\n' > "$CFG"; fi
ROWS="$OUT/rows.tsv"
: > "$ROWS"

ape() {  # gt est
  "$BIN" eval --gt "$1" --est "$2" --align sim3 --json 2>/dev/null |
    /usr/bin/python3 -c 'import json,sys; print("%.5f" % json.load(sys.stdin)["ape"]["rmse"])' 2>/dev/null || echo "-"
}

run_one() {  # name dataset gt extra-args...
  local name=$1 ds=$2 gt=$3; shift 3
  for robust in huber tdist; do
    for r in $(seq 1 "$RUNS"); do
      local o
      o="$OUT/$(printf '%s' "$name" | tr -c 'A-Za-z0-9_.-' '_')_${robust}_run$r"
      rm -rf "$o"
      if ! "$BIN" run "$ds" --out "$o" --no-progress --config "$CFG" --robust "$robust" --seed "$r" "$@" > "$o.log" 2>&1; then
        printf '%s\t%s\t%s\tFAILED\t-\t-\t-\t-\t-\n' "$name" "$robust" "$r" >> "$ROWS"; continue
      fi
      local a k
      a=$(ape "$gt" "$o/trajectory.txt")
      k=$(ape "$gt" "$o/keyframes.txt")
      /usr/bin/python3 - "$o/run.json" "$name" "$robust" "$r" "$a" "$k" >> "$ROWS" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
print("\t".join(sys.argv[2:7] + ["%d/%d" % (j["frames_tracked"], j["frames"]), str(j["keyframes"]), str(j["lost"]), "%.1f" % j["fps"]]))
PY
    done
  done
}

EXTRA=("$@")
if [ -d "$DATA/kitti00_0-199" ]; then
  run_one "kitti00 fwd" "$DATA/kitti00_0-199" "$DATA/kitti00_0-199/poses.txt" "${EXTRA[@]}"
  run_one "kitti00 bwd" "$DATA/kitti00_0-199" "$DATA/kitti00_0-199/poses.txt" --reverse "${EXTRA[@]}"
else
  echo "robust_bench: $DATA/kitti00_0-199 absent: KITTI skipped" >&2
fi
if [ -d "$DATA/desk_checkerboard" ]; then
  run_one "desk fwd" "$DATA/desk_checkerboard" "$DATA/desk_checkerboard/groundtruth_tum.txt" "${EXTRA[@]}"
  run_one "desk bwd" "$DATA/desk_checkerboard" "$DATA/desk_checkerboard/groundtruth_tum.txt" --reverse "${EXTRA[@]}"
else
  echo "robust_bench: $DATA/desk_checkerboard absent: desk skipped" >&2
fi
for spec in room:circle:1 room:circle:2 room:circle:3 corridor:corridor_laps:1 corridor:corridor_laps:2; do
  IFS=: read -r s t seed <<< "$spec"
  d="$OUT/synth_${s}_$seed"
  [ -f "$d/groundtruth_tum.txt" ] || "$BIN" synth --scene "$s" --trajectory "$t" --frames 400 --seed "$seed" --out "$d" --force > /dev/null
  run_one "synth $s seed $seed" "$d" "$d/groundtruth_tum.txt" "${EXTRA[@]}"
done

{
  echo "| sequence | robust | run | APE all frames [m] | APE keyframes [m] | tracked | keyframes | lost | frames/s |"
  echo "|---|---|---|---|---|---|---|---|---|"
  while IFS=$'\t' read -r a b c d e f g h i; do echo "| $a | $b | $c | $d | $e | $f | $g | $h | $i |"; done < "$ROWS"
} > "$OUT/table.md"
cat "$OUT/table.md"
