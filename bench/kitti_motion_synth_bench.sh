#!/usr/bin/env bash
# KITTI's motion and camera in the synthetic scenes: exact ground truth for the part of KITTI
# that is geometry (a 1241x376 pinhole with KITTI 00's intrinsics, its 10 Hz trajectory with the
# 90-degree turn), none of its image formation. Separates what the real images do from what the
# motion does.
#   bench/kitti_motion_synth_bench.sh [KITTI_DIR] [OUT_DIR] [RUNS] [CONFIG.yaml]
# KITTI_DIR defaults to ../shared/data/kitti00_0-199 (skipped with a message when absent). The
# trajectory is fitted into each scene (`synth` scales it down: the parallax per frame is about
# 5x smaller than KITTI's, so this is a harder, rotation-dominated case). Renders room and
# corridor, plain and --realistic, runs `dsmloop run` forwards and --reverse (default mode), and
# prints APE (Sim(3)) in metres and in % of the path, and the estimated/true rotation summed over
# the frames that turn more than 1 degree.
set -euo pipefail
cd "$(dirname "$0")/.."
KITTI=${1:-../shared/data/kitti00_0-199}
OUT=${2:-out/bench_kitti_motion}
RUNS=${3:-1}
CFG=${4:-}
cfg_args=()
[ -n "$CFG" ] && cfg_args=(--config "$CFG")
BIN=build/bin/dsmloop
if [ ! -f "$KITTI/poses.txt" ] || [ ! -f "$KITTI/times.txt" ] || [ ! -f "$KITTI/calib.txt" ]; then
  echo "kitti_motion_synth_bench: no KITTI sequence with poses.txt, times.txt and calib.txt in $KITTI: skipped"
  exit 0
fi
mkdir -p "$OUT"
# KITTI's camera poses (y down, z forward) into a z-up world, as TUM; KITTI's P0 as the camera.
/usr/bin/python3 - "$KITTI" "$OUT" <<'PY'
import sys, numpy as np
k, out = sys.argv[1], sys.argv[2]
P = np.loadtxt(k + "/poses.txt").reshape(-1, 3, 4)
t = np.loadtxt(k + "/times.txt")
R_up = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # KITTI z -> x, -x -> y, -y -> z
def quat(R):
    w = np.sqrt(max(1e-12, 1 + np.trace(R))) / 2
    return ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)
with open(out + "/kitti_motion_tum.txt", "w") as f:
    for i in range(len(P)):
        R = R_up @ P[i][:, :3]; p = R_up @ P[i][:, 3]
        f.write("%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n" % ((1000 + t[i],) + tuple(p) + quat(R)))
p0 = [l.split()[1:] for l in open(k + "/calib.txt") if l.startswith("P0:")][0]
fx, cx, fy, cy = float(p0[0]), float(p0[2]), float(p0[5]), float(p0[6])
open(out + "/camera.yaml", "w").write(
    "camera:\n  fx: %r\n  fy: %r\n  cx: %r\n  cy: %r\n  width: 1241\n  height: 376\n  rate_hz: 10.0\n"
    "  distortion: [0, 0, 0, 0]\nframes: %d\n" % (fx, fy, cx, cy, len(P)))
PY
FRAMES=$(wc -l < "$OUT/kitti_motion_tum.txt")
printf '| sequence | direction | run | APE m | %% of path | rotation est/true in turns |\n|---|---|---|---|---|---|\n'
for scene in room corridor; do
  for real in "" "--realistic"; do
    name=$scene${real:+_realistic}
    ds="$OUT/$name"
    [ -f "$ds/groundtruth_tum.txt" ] || "$BIN" synth --scene "$scene" --trajectory "$OUT/kitti_motion_tum.txt" \
      --frames "$FRAMES" --config "$OUT/camera.yaml" --pinhole $real --out "$ds" --force > "$ds.synth.log" 2>&1
    for dir in "" "--reverse"; do
      for r in $(seq 1 "$RUNS"); do
        o="$OUT/out_${name}${dir:+_rev}_$r"
        rm -rf "$o"
        if ! "$BIN" run "$ds" $dir --out "$o" --no-progress "${cfg_args[@]}" > "$o.log" 2>&1; then
          echo "| $name | ${dir:-forwards} | $r | FAILED | - | - |"; continue
        fi
        "$BIN" eval --gt "$ds/groundtruth_tum.txt" --est "$o/trajectory.txt" --align sim3 --json 2>/dev/null > "$o/ape.json"
        /usr/bin/python3 - "$ds/groundtruth_tum.txt" "$o/trajectory.txt" "$o/ape.json" "$name" "${dir:-forwards}" "$r" <<'PY'
import sys, json, numpy as np
g = np.loadtxt(sys.argv[1]); e = np.loadtxt(sys.argv[2]); ape = json.load(open(sys.argv[3]))["ape"]["rmse"]
path = np.linalg.norm(np.diff(g[:, 1:4], axis=0), axis=1).sum()
def R(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)], [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)],
                     [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]])
ang = lambda M: np.arccos(np.clip((np.trace(M) - 1) / 2, -1, 1))
gi = {round(t, 4): k for k, t in enumerate(g[:, 0])}
se = sg = 0.0
for a, b in zip(e[:-1], e[1:]):
    i, j = gi.get(round(a[0], 4)), gi.get(round(b[0], 4))
    if i is None or j is None: continue
    dg = ang(R(g[i, 4:8]).T @ R(g[j, 4:8]))
    if np.degrees(dg) > 1.0: se += ang(R(a[4:8]).T @ R(b[4:8])); sg += dg
print("| %s | %s | %s | %.4f | %.2f | %s |" % (sys.argv[4], sys.argv[5], sys.argv[6], ape, 100 * ape / path,
                                              "%.4f" % (se / sg) if sg > 0 else "-"))
PY
      done
    done
  done
done
