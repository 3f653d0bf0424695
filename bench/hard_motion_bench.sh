#!/usr/bin/env bash
# Hard motion (issue 18): the room's circle at 0.8 m/s with the view swinging 30 degrees either way
# about the image's vertical (0.3 of it about the horizontal) at a frequency that makes the peak
# rotation speed RATE degrees/s, rendered plain and with --realistic (auto-exposure, vignetting,
# response, noise, motion blur), 300 frames at 20 Hz each. Per render: frames with a pose, losses,
# map segments, APE (one Sim(3); and per segment, each aligned on its own) in % of the path, and
# silent failures (frames wrong over 10 frames with no loss reported, docs/eval.md). Writes
# OUT/table.md and OUT/plot.svg (APE per segment and share of frames posed against the rotation
# speed). The subsampled real sequences (frame gap) are bench/subsampled_bench.sh.
#   bench/hard_motion_bench.sh [OUT_DIR] [MODE: det|threaded] [RATES] [RUNS]
# RATES default "50 100 200 300"; RUNS (default 1) runs with seeds 1..RUNS per render.
# EXTRA_YAML (environment): top-level YAML lines appended to the mode file, e.g.
# EXTRA_YAML='photometric: false' to run the realistic renders without their calibration.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench_hard_motion}
MODE=${2:-det}
RATES=${3:-"50 100 200 300"}
RUNS=${4:-1}
BIN=${DSMLOOP_BIN:-build/bin/dsmloop}
[ -x "$BIN" ] || { echo "hard_motion_bench: no $BIN: build first" >&2; exit 2; }
case "$MODE" in det|threaded) ;; *) echo "hard_motion_bench: MODE must be det or threaded" >&2; exit 2 ;; esac
mkdir -p "$OUT"
CFG="$OUT/mode.yaml"
if [ "$MODE" = det ]; then printf 'system:\n  mapping_thread: false\n' > "$CFG"; else printf 'system:\n  mapping_thread: true\n' > "$CFG"; fi
[ -n "${EXTRA_YAML:-}" ] && printf '%s\n' "$EXTRA_YAML" >> "$CFG"
ROWS="$OUT/rows.tsv"
: > "$ROWS"

for rate in $RATES; do
  traj="$OUT/swing_${rate}.tum"
  /usr/bin/python3 - "$rate" "$traj" <<'PY'
import math, sys
rate, path = float(sys.argv[1]), sys.argv[2]
amp = math.radians(30.0)
freq = math.radians(rate) / (2 * math.pi * amp)  # peak of amp * sin(2 pi f t) is 2 pi f amp
def quat(R):
    w = math.sqrt(max(0.0, 1 + R[0][0] + R[1][1] + R[2][2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0][0] - R[1][1] - R[2][2])) / 2, R[2][1] - R[1][2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0][0] + R[1][1] - R[2][2])) / 2, R[0][2] - R[2][0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0][0] - R[1][1] + R[2][2])) / 2, R[1][0] - R[0][1])
    return x, y, z, w
def mul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
with open(path, "w") as f:
    for k in range(320):
        t = k / 20.0
        phi = 0.8 * t / 1.5
        yaw = phi + math.pi / 2 - 0.7  # as the room's circle: out and ahead
        z = [math.cos(yaw), math.sin(yaw), 0.0]; y = [0.0, 0.0, -1.0]
        x = [y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2], y[0] * z[1] - y[1] * z[0]]
        R = [[x[i], y[i], z[i]] for i in range(3)]
        w = amp * math.sin(2 * math.pi * freq * t)
        c, s = math.cos(w), math.sin(w)
        c3, s3 = math.cos(0.3 * w), math.sin(0.3 * w)
        R = mul(mul(R, [[c, 0, s], [0, 1, 0], [-s, 0, c]]), [[1, 0, 0], [0, c3, -s3], [0, s3, c3]])
        p = [1.5 * math.cos(phi), 1.5 * math.sin(phi), 1.35]
        f.write("%d.%09d %.9f %.9f %.9f %.12f %.12f %.12f %.12f\n" % (1500000000 + k // 20, (k % 20) * 50000000, *p, *quat(R)))
PY
  for look in plain realistic; do
    d="$OUT/swing_${rate}_$look"
    extra=()
    [ "$look" = realistic ] && extra=(--realistic)
    [ -f "$d/groundtruth_tum.txt" ] || "$BIN" synth --scene room --trajectory "$traj" --frames 300 --seed 3 "${extra[@]}" --out "$d" --force > /dev/null
    for r in $(seq 1 "$RUNS"); do
      o="$d-run$r"
      rm -rf "$o"
      if ! "$BIN" run "$d" --out "$o" --no-progress --config "$CFG" --seed "$r" > "$o.log" 2>&1; then
        printf '%s\t%s\t%s\tFAILED\n' "$rate" "$look" "$r" >> "$ROWS"; continue
      fi
      /usr/bin/python3 - "$o/run.json" "$d/groundtruth_tum.txt" "$rate" "$look" "$r" >> "$ROWS" <<'PY'
import json, math, sys
j = json.load(open(sys.argv[1]))
gt = [[float(v) for v in l.split()[1:4]] for l in open(sys.argv[2]) if l.strip() and not l.startswith("#")]
path = sum(math.dist(a, b) for a, b in zip(gt, gt[1:]))
ape = j.get("ape_sim3", {}).get("rmse")
seg = j.get("ape_per_segment", {}).get("weighted_rmse")
sf = j.get("silent_failures")
pct = lambda v: "%.3f" % (100 * v / path) if v is not None else "-"
print("\t".join(sys.argv[3:6] + ["%d/%d" % (j["frames_tracked"], j["frames"]), str(j["lost"]), str(j.get("segments", "-")),
                                 pct(ape), pct(seg), "%d/%d" % (sf["failures"], sf["checked"]) if sf else "-"]))
PY
    done
  done
done

/usr/bin/python3 - "$ROWS" "$OUT/plot.svg" > "$OUT/table.md" <<'PY'
import sys
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
print("| peak rotation [deg/s] | images | run | frames posed | losses | segments | APE [% of path] | APE per segment [% of path] | silent failures |")
print("|---|---|---|---|---|---|---|---|---|")
for r in rows: print("| " + " | ".join(r) + " |")
# The plot: APE per segment (left axis, % of path) and share posed (right axis) against the rate.
ok = [r for r in rows if len(r) > 4 and r[7] != "-"]
W, H, m = 640, 360, 50
rates = sorted({float(r[0]) for r in rows}) or [1.0]
xmax = max(rates) * 1.1
ymax = max([float(r[7]) for r in ok] + [0.1]) * 1.2
X = lambda v: m + v / xmax * (W - 2 * m)
Y = lambda v, top: H - m - v / top * (H - 2 * m)
svg = ['<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d"><rect width="100%%" height="100%%" fill="white"/>' % (W, H),
       '<line x1="%d" y1="%d" x2="%d" y2="%d" stroke="black"/>' % (m, H - m, W - m, H - m),
       '<line x1="%d" y1="%d" x2="%d" y2="%d" stroke="black"/>' % (m, m, m, H - m),
       '<text x="%d" y="%d" font-size="12" font-family="sans-serif">peak rotation speed [deg/s]</text>' % (W / 2 - 70, H - 12),
       '<text x="8" y="20" font-size="12" font-family="sans-serif">APE per segment [%% of path] (max %.2g); dashed: share of frames posed</text>' % ymax]
for v in rates:
    svg.append('<text x="%.1f" y="%d" font-size="11" font-family="sans-serif">%g</text>' % (X(v) - 8, H - m + 15, v))
for look, colour in (("plain", "#1f5fbf"), ("realistic", "#c0392b")):
    pts = sorted((float(r[0]), float(r[7])) for r in ok if r[1] == look)
    posed = sorted((float(r[0]), int(r[3].split("/")[0]) / max(1, int(r[3].split("/")[1]))) for r in rows if r[1] == look and "/" in r[3])
    if pts:
        svg.append('<polyline fill="none" stroke="%s" stroke-width="2" points="%s"/>' % (colour, " ".join("%.1f,%.1f" % (X(a), Y(b, ymax)) for a, b in pts)))
    if posed:
        svg.append('<polyline fill="none" stroke="%s" stroke-dasharray="5,4" points="%s"/>' % (colour, " ".join("%.1f,%.1f" % (X(a), Y(b, 1.0)) for a, b in posed)))
    svg.append('<text x="%d" y="%d" font-size="12" fill="%s" font-family="sans-serif">%s</text>' % (W - m - 70, m + (0 if look == "plain" else 16), colour, look))
svg.append("</svg>")
open(sys.argv[2], "w").write("\n".join(svg) + "\n")
PY
cat "$OUT/table.md"
echo "plot: $OUT/plot.svg"
