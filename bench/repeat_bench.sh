#!/usr/bin/env bash
# Run-to-run spread of `dsmloop run` in the default (threaded) mode: the same sequence N times,
# forwards and backwards. Threaded runs are not bit-for-bit repeatable (the mapper's timing
# decides which frames become keyframes; the deterministic mode, system.mapping_thread: false,
# is), so one run is one draw; the papers report medians over runs.
#   bench/repeat_bench.sh DATASET [N] [OUT_DIR] [CONFIG.yaml]
# Prints per direction: every run's APE RMSE (Sim(3), against the dataset's own ground truth as
# `dsmloop run` reports it), min / median / max, in how many runs every frame had a pose, and the
# silent failures (frames wrong over the 10 frames before them while no loss was reported,
# docs/eval.md) and reported losses summed over the runs.
set -euo pipefail
cd "$(dirname "$0")/.."
DS=${1:?usage: bench/repeat_bench.sh DATASET [N] [OUT_DIR] [CONFIG.yaml]}
N=${2:-5}
OUT=${3:-out/bench_repeat}
CFG=${4:-}
BIN=${DSMLOOP_BIN:-build/bin/dsmloop}
if [ ! -e "$DS" ]; then echo "repeat_bench: $DS not found: skipped"; exit 0; fi
mkdir -p "$OUT"
cfg_args=()
[ -n "$CFG" ] && cfg_args=(--config "$CFG")
name=$(basename "$DS")
echo "| sequence | direction | APE rmse [m] per run | min / median / max | runs with every frame posed | silent failures (runs with any) | losses |"
echo "|---|---|---|---|---|---|---|"
for dir in forwards backwards; do
  extra=(); [ $dir = backwards ] && extra=(--reverse)
  apes=(); full=0; silent=0; silent_runs=0; lost=0
  for r in $(seq 1 "$N"); do
    o="$OUT/${name}_${dir}_$r"; rm -rf "$o"
    if ! "$BIN" run "$DS" --out "$o" --no-progress "${cfg_args[@]}" "${extra[@]}" > "$o.log" 2>&1; then
      apes+=("FAILED"); continue
    fi
    # run.json has the APE (ape_sim3, when the dataset has ground truth) and the frame counts.
    read -r a f sf l < <(/usr/bin/python3 -c "import json; j=json.load(open('$o/run.json')); a=j.get('ape_sim3'); s=j.get('silent_failures'); print('%.4f' % a['rmse'] if a else '-', int(j['frames_tracked']==j['frames']), s['failures'] if s else 0, j['lost'])")
    apes+=("$a")
    full=$((full + f)); silent=$((silent + sf)); lost=$((lost + l))
    if [ "$sf" -gt 0 ]; then silent_runs=$((silent_runs + 1)); fi
  done
  stats=$(printf '%s\n' "${apes[@]}" | /usr/bin/python3 -c '
import sys
v = sorted(float(x) for x in sys.stdin.read().split() if x.replace(".", "", 1).isdigit())
print("%.4f / %.4f / %.4f" % (v[0], v[len(v) // 2], v[-1]) if v else "-")')
  echo "| $name | $dir | ${apes[*]} | $stats | $full of $N | $silent ($silent_runs) | $lost |"
done
