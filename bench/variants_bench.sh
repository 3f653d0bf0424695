#!/usr/bin/env bash
# Option variants side by side on every sequence at hand, as one table (issue 19: the robust
# model, the covisible selection, coarse-to-fine against today's defaults).
#   bench/variants_bench.sh [OUT_DIR] [MODE: det|threaded] [RUNS] [VARIANTS]
# VARIANTS: space-separated NAME=ARGS, the ARGS given to `dsmloop run` with commas for spaces;
# default "huber=--robust,huber tdist=--robust,tdist". A variant that needs a YAML setting names
# a --config file; OUT_DIR/mode.yaml (the mode) is merged in front of it by `run`'s own --config
# handling only once, so such a variant sets `system.mapping_thread` itself. Example:
#   bench/variants_bench.sh out/cov det 3 "share= distance=--config,cov.yaml"
# Sequences: the shared real ones (KITTI 00 frames 0-199 and the desk, forwards and backwards;
# skipped with a note when ../shared/data is absent; DSMLOOP_DATA overrides the folder) and
# rendered ones, 400 frames each: room circle seeds 1-3, room figure8 and excursion (revisits),
# corridor laps seeds 1-2. Runs use seeds 1..RUNS. APE: RMSE after Sim(3) alignment over all
# frames and over the keyframes (`dsmloop eval --align sim3`, evo_ape -as); silent failures
# (frames wrong over 10 frames without a reported loss, `dsmloop eval --silent`) and map segments
# from run.json. The EuRoC-driven
# breadth renders are ../shared/tools/breadth_euroc_room.sh OUT -- ARGS.
# Environment: LOOK=realistic renders with --realistic (auto-exposure, vignetting, response curve,
# noise, motion blur, and the photometric calibration files beside the images) into synthr_*
# folders; RENDERS_BOTH_WAYS=1 runs each render backwards too (--reverse); SHARED=0 leaves the
# shared real sequences out.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench_variants}
MODE=${2:-det}
RUNS=${3:-1}
VARIANTS=${4:-"huber=--robust,huber tdist=--robust,tdist"}
LOOK=${LOOK:-plain}
RENDERS_BOTH_WAYS=${RENDERS_BOTH_WAYS:-0}
SHARED=${SHARED:-1}
case "$LOOK" in plain|realistic) ;; *) echo "variants_bench: LOOK must be plain or realistic" >&2; exit 2 ;; esac
BIN=${DSMLOOP_BIN:-build/bin/dsmloop}
DATA=${DSMLOOP_DATA:-../shared/data}
[ -x "$BIN" ] || { echo "variants_bench: no $BIN: build first" >&2; exit 2; }
case "$MODE" in det|threaded) ;; *) echo "variants_bench: MODE must be det or threaded" >&2; exit 2 ;; esac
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
  for v in $VARIANTS; do
    local vname=${v%%=*} vargs=${v#*=}
    local -a va=()
    [ -n "$vargs" ] && IFS=, read -r -a va <<< "$vargs"
    # A variant with its own --config: it replaces the mode file (it must set the mode itself).
    local -a cfg=(--config "$CFG")
    for a in "${va[@]}"; do [ "$a" = --config ] && cfg=(); done
    for r in $(seq 1 "$RUNS"); do
      local o
      o="$OUT/$(printf '%s' "$name" | tr -c 'A-Za-z0-9_.-' '_')_${vname}_run$r"
      rm -rf "$o"
      if ! "$BIN" run "$ds" --out "$o" --no-progress "${cfg[@]}" "${va[@]}" --seed "$r" "$@" > "$o.log" 2>&1; then
        printf '%s\t%s\t%s\tFAILED\t-\t-\t-\t-\t-\t-\t-\n' "$name" "$vname" "$r" >> "$ROWS"; continue
      fi
      local a k
      a=$(ape "$gt" "$o/trajectory.txt")
      k=$(ape "$gt" "$o/keyframes.txt")
      /usr/bin/python3 - "$o/run.json" "$name" "$vname" "$r" "$a" "$k" >> "$ROWS" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
sf = j.get("silent_failures")  # frames wrong without a reported loss (docs/eval.md), with ground truth
print("\t".join(sys.argv[2:7] + ["%d/%d" % (j["frames_tracked"], j["frames"]), str(j["keyframes"]), str(j["lost"]), "%.1f" % j["fps"],
                                 "%d/%d" % (sf["failures"], sf["checked"]) if sf else "-", str(j.get("segments", "-"))]))
PY
    done
  done
}

if [ "$SHARED" = 0 ]; then
  :
elif [ -d "$DATA/kitti00_0-199" ]; then
  run_one "kitti00 fwd" "$DATA/kitti00_0-199" "$DATA/kitti00_0-199"
  run_one "kitti00 bwd" "$DATA/kitti00_0-199" "$DATA/kitti00_0-199" --reverse
else
  echo "variants_bench: $DATA/kitti00_0-199 absent: KITTI skipped" >&2
fi
if [ "$SHARED" = 0 ]; then
  :
elif [ -d "$DATA/desk_checkerboard" ]; then
  run_one "desk fwd" "$DATA/desk_checkerboard" "$DATA/desk_checkerboard/groundtruth_tum.txt"
  run_one "desk bwd" "$DATA/desk_checkerboard" "$DATA/desk_checkerboard/groundtruth_tum.txt" --reverse
else
  echo "variants_bench: $DATA/desk_checkerboard absent: desk skipped" >&2
fi
for spec in room:circle:1 room:circle:2 room:circle:3 room:figure8:1 room:excursion:1 corridor:corridor_laps:1 corridor:corridor_laps:2; do
  IFS=: read -r s t seed <<< "$spec"
  if [ "$LOOK" = realistic ]; then d="$OUT/synthr_${s}_${t}_$seed"; look=(--realistic); lname=" realistic"
  else d="$OUT/synth_${s}_${t}_$seed"; look=(); lname=""; fi
  [ -f "$d/groundtruth_tum.txt" ] || "$BIN" synth --scene "$s" --trajectory "$t" --frames 400 --seed "$seed" "${look[@]}" --out "$d" --force > /dev/null
  run_one "synth$lname $s $t seed $seed" "$d" "$d/groundtruth_tum.txt"
  if [ "$RENDERS_BOTH_WAYS" = 1 ]; then run_one "synth$lname $s $t seed $seed bwd" "$d" "$d/groundtruth_tum.txt" --reverse; fi
done

# The table: every run, then per sequence and variant the median over the runs.
/usr/bin/python3 - "$ROWS" > "$OUT/table.md" <<'PY'
import sys, statistics as st
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
print("| sequence | variant | run | APE all frames [m] | APE keyframes [m] | tracked | keyframes | lost | frames/s | silent failures | segments |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows: print("| " + " | ".join(r) + " |")
print()
variants = list(dict.fromkeys(r[1] for r in rows))
seqs = list(dict.fromkeys(r[0] for r in rows))
def med(seq, v, col):
    x = [float(r[col]) for r in rows if r[0] == seq and r[1] == v and r[col] not in ("-", "FAILED")]
    return st.median(x) if x else None
print("| sequence | " + " | ".join("%s median APE [m] (keyframes)" % v for v in variants) + " |")
print("|---|" + "---|" * len(variants))
for s in seqs:
    cells = []
    for v in variants:
        a, k, n = med(s, v, 3), med(s, v, 4), med(s, v, 6)
        cells.append("-" if a is None else "%.5f (%s) %s kf" % (a, "-" if k is None else "%.5f" % k, "-" if n is None else "%.0f" % n))
    print("| %s | %s |" % (s, " | ".join(cells)))
PY
cat "$OUT/table.md"
