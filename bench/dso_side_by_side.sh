#!/usr/bin/env bash
# dsmloop and DSO on the same images, one sequence after the other: keyframes, keyframe APE
# (RMSE after Sim(3) alignment, as evo_ape -as: DSO writes keyframe poses only), first tracked
# time and wall time of each whole process. Issue 19's comparison (speed target: 2.5x DSO's
# frame rate; accuracy: the breadth renders of ../shared/tools/breadth_euroc_room.sh).
#   DSO_BIN=/path/to/dso_dataset bench/dso_side_by_side.sh OUT_DIR SEQUENCE... [-- dsmloop run args]
# SEQUENCE: an EuRoC/ASL folder (mav0/cam0 with sensor.yaml: pinhole, with or without
# radial-tangential distortion; a `groundtruth_tum.txt` beside mav0, or mav0/state_groundtruth_
# estimate0/data.csv through `dsmloop eval`) or a KITTI odometry folder (image_0, calib.txt,
# times.txt, poses.txt). DSO is not part of this project: build it yourself from its public
# repository (JakobEngel/dso, without Pangolin the dso_dataset target needs its viewer include
# and calls removed) and point DSO_BIN at it. DSO runs as `preset=0 mode=1 nogui=1 quiet=1`
# (no photometric calibration, not real time); its calibration file is written from the
# sequence's (Pinhole or RadTan, output "none" for pinhole, "crop" with distortion; KITTI
# output 1240x368). Timing: one run each, in turn; for ratios on a shared machine repeat it.
set -uo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] || { echo "usage: DSO_BIN=... bench/dso_side_by_side.sh OUT_DIR SEQUENCE... [-- dsmloop run args]" >&2; exit 2; }
OUT=$1; shift
SEQS=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do SEQS+=("$1"); shift; done
[ "${1:-}" = "--" ] && shift
BIN=${DSMLOOP_BIN:-build/bin/dsmloop}
DSO=${DSO_BIN:-}
[ -x "$BIN" ] || { echo "dso_side_by_side: no $BIN: build first (scripts/build.sh)" >&2; exit 2; }
[ -n "$DSO" ] && [ -x "$DSO" ] || { echo "dso_side_by_side: set DSO_BIN to a dso_dataset binary" >&2; exit 2; }
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)

ape() {  # gt est -> rmse or "-"
  "$BIN" eval --gt "$1" --est "$2" --align sim3 --json 2>/dev/null |
    /usr/bin/python3 -c 'import json,sys; print("%.5f" % json.load(sys.stdin)["ape"]["rmse"])' 2>/dev/null || echo "-"
}
field() {  # yaml key -> the numbers inside its [...]
  grep "^$2:" "$1" | sed 's/.*\[\(.*\)\].*/\1/; s/,/ /g'
}

printf '%-22s %-7s %9s %10s %10s %9s %8s\n' sequence system keyframes kf_APE_m first_s wall_s fps
for S in "${SEQS[@]}"; do
  S=$(cd "$S" && pwd) || continue
  name=$(basename "$S")
  D=$OUT/$name
  rm -rf "$D"; mkdir -p "$D/dso/cam"
  if [ -d "$S/mav0/cam0" ]; then
    Y=$S/mav0/cam0/sensor.yaml
    read -r fx fy cx cy < <(field "$Y" intrinsics)
    read -r w h < <(field "$Y" resolution)
    read -r k1 k2 p1 p2 < <(field "$Y" distortion_coefficients)
    if [ -n "${k1:-}" ] && /usr/bin/python3 -c "import sys; sys.exit(0 if any(abs(float(x))>0 for x in sys.argv[1:]) else 1)" "$k1" "$k2" "$p1" "$p2"; then
      printf 'RadTan %s %s %s %s %s %s %s %s\n%s %s\ncrop\n%s %s\n' "$fx" "$fy" "$cx" "$cy" "$k1" "$k2" "$p1" "$p2" "$w" "$h" "$w" "$h" >"$D/dso/calib.txt"
    else
      printf 'Pinhole %s %s %s %s 0\n%s %s\nnone\n%s %s\n' "$fx" "$fy" "$cx" "$cy" "$w" "$h" "$w" "$h" >"$D/dso/calib.txt"
    fi
    ln -s "$S/mav0/cam0/data" "$D/dso/cam/data"
    tail -n +2 "$S/mav0/cam0/data.csv" | awk -F, '{printf "%d %.9f\n", NR-1, $1/1e9}' >"$D/dso/cam/times.txt"
    GT=$S/groundtruth_tum.txt
    [ -f "$GT" ] || GT=$S/mav0/state_groundtruth_estimate0/data.csv
  elif [ -d "$S/image_0" ]; then
    read -r fx cx fy cy < <(grep '^P0:' "$S/calib.txt" | awk '{print $2, $4, $7, $8}')
    # image size from the first PNG's header (IHDR: width, height big-endian at bytes 16-23)
    read -r w h < <(/usr/bin/python3 -c "import glob,struct; b=open(sorted(glob.glob('$S/image_0/*.png'))[0],'rb').read(24); print(*struct.unpack('>II', b[16:24]))")
    printf 'Pinhole %s %s %s %s 0\n%s %s\ncrop\n%s %s\n' "$fx" "$fy" "$cx" "$cy" "$w" "$h" $((w / 8 * 8)) $((h / 8 * 8)) >"$D/dso/calib.txt"
    ln -s "$S/image_0" "$D/dso/cam/data"
    awk '{printf "%d %.9f\n", NR-1, $1}' "$S/times.txt" >"$D/dso/cam/times.txt"
    # KITTI poses -> TUM with the times (dsmloop eval reads both; TUM keeps the timestamps DSO writes)
    /usr/bin/python3 - "$S" "$D/gt_tum.txt" <<'EOF'
import sys, numpy as np
s, out = sys.argv[1], sys.argv[2]
t = np.loadtxt(s + '/times.txt'); P = np.loadtxt(s + '/poses.txt').reshape(-1, 3, 4)
with open(out, 'w') as f:
    for ti, p in zip(t, P):
        R = p[:, :3]; U, _, Vt = np.linalg.svd(R); R = U @ Vt
        w = np.sqrt(max(1e-12, 1 + np.trace(R))) / 2
        q = [(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w]
        f.write('%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n' % (ti, *p[:, 3], *q))
EOF
    GT=$D/gt_tum.txt
  else
    echo "$name: neither an EuRoC nor a KITTI folder, skipped" >&2; continue
  fi
  frames=$(wc -l <"$D/dso/cam/times.txt")
  t0=$(date +%s.%N)
  (cd "$D/dso" && "$DSO" files="$D/dso/cam/data" calib="$D/dso/calib.txt" preset=0 mode=1 nogui=1 nolog=1 quiet=1 >dso.log 2>&1)
  t1=$(date +%s.%N)
  "$BIN" run "$S" --out "$D/dsmloop" --no-progress "$@" >"$D/dsmloop.log" 2>&1
  t2=$(date +%s.%N)
  for sys in dso dsmloop; do
    if [ $sys = dso ]; then est=$D/dso/result.txt; wall=$(echo "$t1 - $t0" | bc); else est=$D/dsmloop/keyframes.txt; wall=$(echo "$t2 - $t1" | bc); fi
    if [ ! -s "$est" ]; then printf '%-22s %-7s %9s\n' "$name" $sys "no result"; continue; fi
    nk=$(grep -vc '^#' "$est")
    first=$(/usr/bin/python3 -c "
import numpy as np; e=np.loadtxt('$est', comments='#', ndmin=2); t=np.loadtxt('$D/dso/cam/times.txt', ndmin=2)[:,1]
print('%.2f' % (e[:,0].min() - t.min()))")
    fps=$(echo "scale=1; $frames / $wall" | bc)
    printf '%-22s %-7s %9s %10s %10s %9.1f %8s\n' "$name" $sys "$nk" "$(ape "$GT" "$est")" "$first" "$wall" "$fps"
  done
done | tee "$OUT/table.txt"
