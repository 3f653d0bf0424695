#!/usr/bin/env bash
# Robustness of `dsmloop run` to where a sequence starts and ends: KITTI 00 frames k..199-k for
# k = 0, 3, 6, 9, 12 (each a sub-sequence of ../shared/data/kitti00_0-199, made of symbolic
# links in OUT_DIR), forwards and with --reverse. A single sequence gives one draw of a chaotic
# process (a small change anywhere moves its APE by tenths of a metre); the mean and the worst of
# the five say more about a change than the one figure.
#   bench/kitti_starts_bench.sh [OUT_DIR] [CONFIG.yaml]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench_kitti_starts}
CFG=${2:-}
BIN=build/bin/dsmloop
SRC=../shared/data/kitti00_0-199
if [ ! -d "$SRC" ]; then echo "kitti_starts_bench: $SRC not found (shared data absent): skipped"; exit 0; fi
mkdir -p "$OUT"
/usr/bin/python3 - "$SRC" "$OUT" <<'PY'
import os, sys
src, out = sys.argv[1], sys.argv[2]
times = [l for l in open(src + '/times.txt').read().split('\n') if l.strip()]
poses = [l for l in open(src + '/poses.txt').read().split('\n') if l.strip()]
for k in [0, 3, 6, 9, 12]:
    d = '%s/seq_k%d' % (out, k)
    os.makedirs(d + '/image_0', exist_ok=True)
    open(d + '/calib.txt', 'w').write(open(src + '/calib.txt').read())
    s, e = k, len(times) - 1 - k
    open(d + '/times.txt', 'w').write('\n'.join(times[s:e + 1]) + '\n')
    open(d + '/poses.txt', 'w').write('\n'.join(poses[s:e + 1]) + '\n')
    for i, f in enumerate(range(s, e + 1)):
        dst = d + '/image_0/%06d.png' % i
        if not os.path.lexists(dst):
            os.symlink(os.path.abspath(src + '/image_0/%06d.png' % f), dst)
PY
cfg_args=()
[ -n "$CFG" ] && cfg_args=(--config "$CFG")
for dir in fwd rev; do
  line="| $dir |"; vals=()
  for k in 0 3 6 9 12; do
    ds="$OUT/seq_k$k"; o="$OUT/run_k${k}_$dir"; rm -rf "$o"
    extra=(); [ "$dir" = rev ] && extra=(--reverse)
    if ! "$BIN" run "$ds" --out "$o" --no-progress "${cfg_args[@]}" "${extra[@]}" > "$o.log" 2>&1; then
      line="$line FAILED |"; continue
    fi
    ape=$("$BIN" eval --gt "$ds/poses.txt" --est "$o/trajectory.txt" --align sim3 --json 2>/dev/null |
          /usr/bin/python3 -c 'import json,sys; print("%.3f" % json.load(sys.stdin)["ape"]["rmse"])')
    cov=$(/usr/bin/python3 -c "import json; j=json.load(open('$o/run.json')); print('' if j['frames_tracked']==j['frames'] else ' (%d/%d)' % (j['frames_tracked'], j['frames']))")
    line="$line $ape$cov |"; vals+=("$ape")
  done
  stats=$(printf '%s\n' "${vals[@]}" | /usr/bin/python3 -c 'import sys; v=[float(x) for x in sys.stdin.read().split()]; print("%.3f | %.3f" % (sum(v)/len(v), max(v)) if v else "- | -")')
  echo "$line $stats |"
done
