#!/usr/bin/env bash
# Loop closure off against on over a list of datasets: APE (Sim(3)-aligned, against each
# dataset's ground truth), accepted loops, false loops and revisit recall (bench/loop_truth.py),
# frames/s. One Markdown row per dataset, direction and run.
#
# usage: bench/loop_bench.sh OUT_DIR MAX_DIST_M "DATASET[:flags]..." [RUNS] [EXTRA RUN ARGS...]
#   e.g. bench/loop_bench.sh out/lb 10 "../shared/data/kitti00_0-199 ../shared/data/kitti00_0-199:--reverse" 2
# The ground truth for the loop check is DATASET/groundtruth_tum.txt, or the TUM file named by
# LOOP_GT for every dataset of the call. Runs already done (run.json present) are reused.
set -euo pipefail
out=$1; maxd=$2; sets=$3; runs=${4:-1}; shift 4 || shift $#
bin=${DSMLOOP_BIN:-build/bin/dsmloop}
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
echo "| dataset | flags | run | APE off [m] | APE on [m] | on/off | loops | false | recall | fps off | fps on |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for spec in $sets; do
  ds=${spec%%:*}; flags=""
  [[ "$spec" == *:* ]] && flags=${spec#*:}; flags=${flags//,/ }
  name=$(basename "$ds")${flags// /}
  gt=${LOOP_GT:-$ds/groundtruth_tum.txt}
  mkdir -p "$out/$name"
  for r in $(seq 1 "$runs"); do
    for l in off on; do
      d="$out/$name/$l.$r"
      [ -f "$d/run.json" ] || $bin run "$ds" $flags --loop $l --out "$d" --no-progress "$@" > "$d.log" 2>&1 || true
    done
    get() { /usr/bin/python3 -c "import json,sys;d=json.load(open('$1/run.json'));print($2)" 2>/dev/null || echo nan; }
    aoff=$(get "$out/$name/off.$r" "round(d['ape_sim3']['rmse'],4)"); aon=$(get "$out/$name/on.$r" "round(d['ape_sim3']['rmse'],4)")
    foff=$(get "$out/$name/off.$r" "round(d['fps'],1)"); fon=$(get "$out/$name/on.$r" "round(d['fps'],1)")
    truth=$(/usr/bin/python3 "$here/loop_truth.py" "$out/$name/on.$r" "$gt" --max-dist "$maxd" 2>/dev/null || echo '{}')
    acc=$(echo "$truth" | /usr/bin/python3 -c "import json,sys;d=json.load(sys.stdin);print(d.get('accepted','nan'),d.get('false','nan'),d.get('recall','nan'))")
    ratio=$(/usr/bin/python3 -c "print(round($aon/$aoff,3))" 2>/dev/null || echo nan)
    set -- $acc "$@"; a1=$1; a2=$2; a3=$3; shift 3
    echo "| $(basename "$ds") | ${flags:--} | $r | $aoff | $aon | $ratio | $a1 | $a2 | $a3 | $foff | $fon |"
  done
done
