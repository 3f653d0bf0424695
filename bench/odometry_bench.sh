#!/usr/bin/env bash
# Accuracy and speed of `dsmloop run` (issue 5 / issue 4 figures), written as a Markdown table.
#   bench/odometry_bench.sh [OUT_DIR] [RUNS]
# Real sequences from ../shared/data (skipped when absent), forwards and with --reverse, FAST
# corners on and off; synthetic room and corridor sequences rendered by `dsmloop synth` for three
# seeds; a 1000-frame synthetic sequence for speed. APE is the RMSE of positions after Sim(3)
# alignment (evo_ape -as), computed by `dsmloop eval`. Default mode (mapping thread on).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench_odometry}
RUNS=${2:-1}
BIN=build/bin/dsmloop
DATA=../shared/data
mkdir -p "$OUT"
ROWS="$OUT/rows.tsv"
: > "$ROWS"

run_one() {  # name dataset gt extra-args...
  local name=$1 ds=$2 gt=$3; shift 3
  for r in $(seq 1 "$RUNS"); do
    local o
    o="$OUT/$(printf '%s' "$name" | tr -c 'A-Za-z0-9_.-' '_')/run$r"
    rm -rf "$o"
    mkdir -p "$(dirname "$o")"
    if ! "$BIN" run "$ds" --out "$o" --no-progress "$@" > "$o.log" 2>&1; then
      printf '%s\t%s\tFAILED\t-\t-\t-\t-\t-\n' "$name" "$r" >> "$ROWS"; continue
    fi
    local ape
    ape=$("$BIN" eval --gt "$gt" --est "$o/trajectory.txt" --align sim3 --json 2>/dev/null |
          /usr/bin/python3 -c 'import json,sys; print("%.4f" % json.load(sys.stdin)["ape"]["rmse"])' || echo "-")
    /usr/bin/python3 - "$o/run.json" "$name" "$r" "$ape" >> "$ROWS" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
print("\t".join([sys.argv[2], sys.argv[3], sys.argv[4], "%d/%d" % (j["frames_tracked"], j["frames"]),
                 str(j["keyframes"]), str(j["lost"]), "%.1f" % j["fps"], "%.0f" % j["peak_memory_mib"]]))
PY
  done
}

if [ -d "$DATA/kitti00_0-199" ]; then
  for c in on off; do
    run_one "kitti00 fwd corners=$c" "$DATA/kitti00_0-199" "$DATA/kitti00_0-199/poses.txt" --corners $c
    run_one "kitti00 rev corners=$c" "$DATA/kitti00_0-199" "$DATA/kitti00_0-199/poses.txt" --corners $c --reverse
  done
fi
if [ -d "$DATA/desk_checkerboard" ]; then
  for c in on off; do
    run_one "desk fwd corners=$c" "$DATA/desk_checkerboard" "$DATA/desk_checkerboard/groundtruth_tum.txt" --corners $c
    run_one "desk rev corners=$c" "$DATA/desk_checkerboard" "$DATA/desk_checkerboard/groundtruth_tum.txt" --corners $c --reverse
  done
fi
if [ -d "$DATA/euroc_V1_01_micro" ]; then
  o="$OUT/euroc_micro"; rm -rf "$o"
  "$BIN" run "$DATA/euroc_V1_01_micro" --out "$o" --no-progress > "$o.log" 2>&1
  /usr/bin/python3 -c "import json; j=json.load(open('$o/run.json')); print('euroc micro (static)\t1\tno init: %s\t%d/%d\t%d\t%d\t%.1f\t%.0f' % (j['frames_tracked']==0, j['frames_tracked'], j['frames'], j['keyframes'], j['lost'], j['fps'], j['peak_memory_mib']))" >> "$ROWS"
fi
for scene in room:circle corridor:corridor_laps; do
  s=${scene%%:*}; t=${scene##*:}
  for seed in 1 2 3; do
    d="$OUT/synth_${s}_$seed"
    [ -f "$d/groundtruth_tum.txt" ] || "$BIN" synth --scene "$s" --trajectory "$t" --frames 400 --seed $seed --out "$d" --force > /dev/null
    len=$(/usr/bin/python3 -c "import numpy as np; g=np.loadtxt('$d/groundtruth_tum.txt'); print('%.2f' % np.linalg.norm(np.diff(g[:,1:4],axis=0),axis=1).sum())")
    run_one "synth $s seed $seed (path ${len} m)" "$d" "$d/groundtruth_tum.txt"
  done
done
d="$OUT/synth_room_1000"
[ -f "$d/groundtruth_tum.txt" ] || "$BIN" synth --scene room --trajectory figure8 --frames 1000 --seed 7 --out "$d" --force > /dev/null
run_one "synth room figure8 1000 frames" "$d" "$d/groundtruth_tum.txt"

{
  echo "| sequence | run | APE rmse [m] | tracked | keyframes | lost | frames/s | peak MiB |"
  echo "|---|---|---|---|---|---|---|---|"
  while IFS=$'\t' read -r a b c d e f g h; do echo "| $a | $b | $c | $d | $e | $f | $g | $h |"; done < "$ROWS"
} > "$OUT/table.md"
cat "$OUT/table.md"
