#!/usr/bin/env bash
# Fast motion on real images: the shared KITTI 00 (frames 0-199, 10 Hz) and desk (20 Hz)
# sequences with only every s-th frame kept (symbolic links in OUT_DIR, timestamps and ground
# truth as they are), `dsmloop run` forwards and with --reverse. The image moves s times as far
# between frames: what the peers fail on ("short, fast or subsampled real sequences").
#   bench/subsampled_bench.sh [OUT_DIR] [CONFIG.yaml] [STEPS]
# STEPS defaults to "2 3 4" for KITTI and "3 5 8" for the desk ("K:2,3 D:3,5" picks them).
# Prints one markdown row per sequence and direction: frames with a pose, losses, keyframes,
# APE RMSE after Sim(3) alignment (`dsmloop eval --gt COPY --align sim3`, as evo_ape -as), frames/s,
# map segments and silent failures (frames wrong over 10 frames with no loss reported).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench_subsampled}
CFG=${2:-}
STEPS=${3:-"K:2,3,4 D:3,5,8"}
BIN=build/bin/dsmloop
KITTI=../shared/data/kitti00_0-199
DESK=../shared/data/desk_checkerboard
if [ ! -d "$KITTI" ] && [ ! -d "$DESK" ]; then echo "subsampled_bench: shared data absent: skipped"; exit 0; fi
mkdir -p "$OUT"
ksteps=$(echo "$STEPS" | tr ' ' '\n' | sed -n 's/^K://p' | tr ',' ' ')
dsteps=$(echo "$STEPS" | tr ' ' '\n' | sed -n 's/^D://p' | tr ',' ' ')
/usr/bin/python3 - "$KITTI" "$DESK" "$OUT" "$ksteps" "$dsteps" <<'PY'
import os, sys
kitti, desk, out, ks, ds = sys.argv[1:6]
def link(src, dst):
    if not os.path.lexists(dst):
        os.symlink(os.path.abspath(src), dst)
if os.path.isdir(kitti):
    times = [l for l in open(kitti + '/times.txt').read().split('\n') if l.strip()]
    poses = [l for l in open(kitti + '/poses.txt').read().split('\n') if l.strip()]
    for s in [int(x) for x in ks.split()]:
        d = '%s/kitti_every%d' % (out, s)
        os.makedirs(d + '/image_0', exist_ok=True)
        idx = list(range(0, len(times), s))
        open(d + '/calib.txt', 'w').write(open(kitti + '/calib.txt').read())
        open(d + '/times.txt', 'w').write('\n'.join(times[i] for i in idx) + '\n')
        open(d + '/poses.txt', 'w').write('\n'.join(poses[i] for i in idx) + '\n')
        for j, i in enumerate(idx):
            link(kitti + '/image_0/%06d.png' % i, d + '/image_0/%06d.png' % j)
if os.path.isdir(desk):
    lines = open(desk + '/mav0/cam0/data.csv').read().split('\n')
    head = [l for l in lines if l.startswith('#')]
    rows = [l for l in lines if l.strip() and not l.startswith('#')]
    for s in [int(x) for x in ds.split()]:
        d = '%s/desk_every%d' % (out, s)
        os.makedirs(d + '/mav0/cam0/data', exist_ok=True)
        open(d + '/mav0/cam0/sensor.yaml', 'w').write(open(desk + '/mav0/cam0/sensor.yaml').read())
        open(d + '/groundtruth_tum.txt', 'w').write(open(desk + '/groundtruth_tum.txt').read())
        sel = rows[::s]
        open(d + '/mav0/cam0/data.csv', 'w').write('\n'.join(head + sel) + '\n')
        for r in sel:
            name = r.split(',')[1].strip()
            link(desk + '/mav0/cam0/data/' + name, d + '/mav0/cam0/data/' + name)
PY
cfg_args=()
[ -n "$CFG" ] && cfg_args=(--config "$CFG")
echo "| sequence | direction | frames with a pose | lost | keyframes | APE rmse [m] | frames/s | segments | silent failures |"
echo "|---|---|---|---|---|---|---|---|---|"
for ds in "$OUT"/kitti_every* "$OUT"/desk_every*; do
  [ -d "$ds" ] || continue
  name=$(basename "$ds")
  for dir in forwards backwards; do
    o="$OUT/run_${name}_$dir"; rm -rf "$o"
    extra=(); [ $dir = backwards ] && extra=(--reverse)
    if ! "$BIN" run "$ds" --out "$o" --no-progress "${cfg_args[@]}" "${extra[@]}" > "$o.log" 2>&1; then
      echo "| $name | $dir | FAILED: $(tail -1 "$o.log") | | | | | | |"; continue
    fi
    # The copy itself is the ground truth: `dsmloop eval` reads its poses with their timestamps,
    # so a run with lost frames is scored on the frames it posed.
    ape=$("$BIN" eval --gt "$ds" --est "$o/trajectory.txt" --align sim3 --json 2>/dev/null |
          /usr/bin/python3 -c 'import json,sys; print("%.4f" % json.load(sys.stdin)["ape"]["rmse"])' 2>/dev/null || echo "-")
    # Silent failures: frames wrong over 10 frames with no loss reported (docs/eval.md), on the copy.
    silent=$("$BIN" eval --gt "$ds" --est "$o/trajectory.txt" --silent --json 2>/dev/null |
          /usr/bin/python3 -c 'import json,sys; s=json.load(sys.stdin)["silent_failures"]; print("%d/%d" % (s["failures"], s["checked"]))' 2>/dev/null || echo "-")
    /usr/bin/python3 -c "import json; j=json.load(open('$o/run.json')); print('| $name | $dir | %d/%d | %d | %d | $ape | %.1f | %s | $silent |' % (j['frames_tracked'], j['frames'], j['lost'], j['keyframes'], j['fps'], j.get('segments', '-')))"
  done
done
