#!/usr/bin/env bash
# What the focal length does to a KITTI run: copies of a KITTI sequence (symbolic links to its
# images) whose calib.txt has fx and fy (P[0], P[5], and P[3] with fx) scaled by each s, then
# `dsmloop run` forwards and with --reverse. Prints one markdown row per scale: APE (Sim(3)),
# the focal scale the map ended with (run.json camera.focal_scale) and the GT-free scale step of
# bench/ground_height.py (last of 4 parts over the first).
#   bench/focal_scale_bench.sh [KITTI_DIR] [OUT_DIR] [SCALES] [CONFIG.yaml]
# SCALES defaults to "1.016 1.008 1.0 0.992 0.984 0.976 0.968 0.95". With a CONFIG of
# `system: {ba: {focal_prior: 0}}` the given (scaled) focal length is used as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
KITTI=${1:-../shared/data/kitti00_0-199}
OUT=${2:-out/bench_focal_scale}
SCALES=${3:-"1.016 1.008 1.0 0.992 0.984 0.976 0.968 0.95"}
CFG=${4:-}
BIN=build/bin/dsmloop
if [ ! -f "$KITTI/calib.txt" ] || [ ! -f "$KITTI/poses.txt" ]; then
  echo "focal_scale_bench: no KITTI sequence with calib.txt and poses.txt in $KITTI: skipped"; exit 0
fi
mkdir -p "$OUT"
IMAGES=$(ls "$KITTI" | grep -m1 '^image_[01]$')
cfg_args=()
[ -n "$CFG" ] && cfg_args=(--config "$CFG")
echo "| fx, fy scale | forwards APE [m] | backwards APE [m] | refined focal scale fwd / rev | height step fwd / rev |"
echo "|---|---|---|---|---|"
for s in $SCALES; do
  d="$OUT/kitti_f$s"
  mkdir -p "$d"
  ln -sfn "$(cd "$KITTI" && pwd)/$IMAGES" "$d/$IMAGES"
  cp "$KITTI/times.txt" "$KITTI/poses.txt" "$d/"
  /usr/bin/python3 - "$KITTI/calib.txt" "$d/calib.txt" "$s" <<'PY'
import sys
src, dst, s = sys.argv[1], sys.argv[2], float(sys.argv[3])
out = []
for line in open(src):
    p = line.split()
    if len(p) == 13:
        v = [float(x) for x in p[1:]]
        v[0] *= s; v[3] *= s; v[5] *= s
        line = p[0] + ' ' + ' '.join('%.12e' % x for x in v) + '\n'
    out.append(line)
open(dst, 'w').write(''.join(out))
PY
  row="| $s |"; foc=""; step=""
  for dir in fwd rev; do
    o="$OUT/run_f${s}_$dir"; rm -rf "$o"
    extra=(); [ "$dir" = rev ] && extra=(--reverse)
    if ! "$BIN" run "$d" --out "$o" --no-progress "${cfg_args[@]}" "${extra[@]}" > "$o.log" 2>&1; then
      row="$row FAILED |"; foc="$foc -"; step="$step -"; continue
    fi
    row="$row $(/usr/bin/python3 -c "import json; print('%.3f' % json.load(open('$o/run.json'))['ape_sim3']['rmse'])") |"
    foc="$foc $(/usr/bin/python3 -c "import json; print('%.4f' % json.load(open('$o/run.json')).get('camera', {}).get('focal_scale', 1.0))")"
    step="$step $(/usr/bin/python3 bench/ground_height.py "$o" --parts 4 2>/dev/null | tail -1 | awk -F'|' '{gsub(/ /, "", $6); print $6}')"
  done
  echo "$row $(echo $foc | sed 's/ / \/ /') | $(echo $step | sed 's/ / \/ /') |"
done
