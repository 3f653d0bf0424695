#!/usr/bin/env bash
# Localisation in a saved map (docs/run.md "Localisation"): pairs of rendered sessions over the
# same scene. Session A runs from the trajectory's start (or from A_START) and saves its map;
# session B starts at START seconds (other timestamps) and runs with --load-map of A's map, then again
# with --localise-only. Per pair and mode: B's APE in A's frame (A's Sim(3) alignment for both,
# bench/localisation_eval.py) as a share of B's path, B's APE with its own alignment, the share
# of B's frames in the map's frame, when B was first placed (frames, sequence s), loops, fps.
#
# A real sequence is split instead: "DATASET@FRAME" runs A on frames [0, FRAME) and B on the
# rest (the same ground truth, DATASET/groundtruth_tum.txt).
#
# usage: bench/localisation_bench.sh OUT_DIR "SCENE:TRAJECTORY:SEED:[A_START/]START[:realistic]|DATASET@FRAME..." [EXTRA RUN ARGS...]
#   e.g. bench/localisation_bench.sh out/loc "room:circle:3:5 ../shared/data/desk_checkerboard@368" --config det.yaml
# Frames: A 240, B 200 (LOC_FRAMES_A, LOC_FRAMES_B). Runs already done (run.json present) are reused.
set -euo pipefail
out=$1; pairs=$2; shift 2
bin=${DSMLOOP_BIN:-build/bin/dsmloop}
here=$(cd "$(dirname "$0")" && pwd)
fa=${LOC_FRAMES_A:-240}; fb=${LOC_FRAMES_B:-200}
mkdir -p "$out"
echo "| scene | trajectory | seed | B start [s] | mode | APE A [m] | APE B in A's frame [m] | share of path | APE B own [m] | in map frame | first placed [frames] | [s] | loops | fps |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
for spec in $pairs; do
  if [[ "$spec" == *@* ]]; then
    ds=${spec%@*}; split=${spec##*@}; d="$out/$(basename "$ds")@$split"; mkdir -p "$d"
    [ -f "$d/run_a/run.json" ] || $bin run "$ds" --end "$split" --out "$d/run_a" --save-map "$d/a.map" --no-progress "$@" > "$d/run_a.log" 2>&1 || true
    scene=$(basename "$ds"); traj="A frames 0-$split, B the rest"; seed=-; start=-; real=""
    gta="$ds/groundtruth_tum.txt"; gtb=$gta; bds=$ds; bflags=(--start "$split")
  else
    IFS=: read -r scene traj seed start real <<< "$spec"
    bds=""; bflags=()
  fi
  if [ -z "$bds" ]; then
  name="$scene-$(basename "$traj" .txt)-$seed-${start//\//_}${real:+-$real}"
  d="$out/$name"; mkdir -p "$d"
  extra=(--scene "$scene" --trajectory "$traj" --seed "$seed" --pinhole --force)
  [ -n "${real:-}" ] && extra+=(--realistic)
  astart=0; bstart=$start
  if [[ "$start" == */* ]]; then astart=${start%/*}; bstart=${start#*/}; fi
  printf 'trajectory:\n  start_s: %s\n' "$astart" > "$d/a.yaml"
  printf 'trajectory:\n  start_s: %s\nstart_time_ns: 1600000000000000000\n' "$bstart" > "$d/b.yaml"
  [ -d "$d/a" ] || $bin synth --config "$d/a.yaml" "${extra[@]}" --frames "$fa" --out "$d/a" > "$d/synth_a.log" 2>&1
  [ -d "$d/b" ] || $bin synth --config "$d/b.yaml" "${extra[@]}" --frames "$fb" --out "$d/b" > "$d/synth_b.log" 2>&1
  [ -f "$d/run_a/run.json" ] || $bin run "$d/a" --out "$d/run_a" --save-map "$d/a.map" --no-progress "$@" > "$d/run_a.log" 2>&1 || true
  gta="$d/a/groundtruth_tum.txt"; gtb="$d/b/groundtruth_tum.txt"; bds="$d/b"
  fi
  for mode in load localise; do
    flags=(--load-map "$d/a.map"); [ $mode = localise ] && flags+=(--localise-only)
    r="$d/run_b_$mode"
    [ -f "$r/run.json" ] || $bin run "$bds" "${bflags[@]}" --out "$r" "${flags[@]}" --no-progress "$@" > "$r.log" 2>&1 || true
    ev=$(/usr/bin/python3 "$here/localisation_eval.py" "$d/run_a" "$gta" "$r" "$gtb" 2>/dev/null || echo '{}')
    row=$(/usr/bin/python3 - "$r/run.json" "$ev" <<'PY'
import json, sys
try:
    j = json.load(open(sys.argv[1]))
except Exception:
    print("| failed |"); sys.exit()
e = json.loads(sys.argv[2]); l = j.get("localisation", {})
f = lambda k, n=4: ("%.*f" % (n, e[k])) if k in e else "nan"
print("| %s | %s | %s | %s | %s | %s | %s | %d | %.1f |" % (f("ape_a"), f("ape_b_in_a"), ("%.3f %%" % (100 * e["share"])) if "share" in e else "nan",
      f("ape_b_own"), "%d/%d" % (l.get("frames_in_map_frame", 0), j.get("frames_tracked", 0)),
      l.get("first_localised_frames", "never"), ("%.2f" % l["first_localised_sequence_s"]) if "first_localised_sequence_s" in l else "-",
      j["loops"].get("accepted", 0), j.get("fps", 0)))
PY
)
    echo "| $scene | $(basename "$traj" .txt) | $seed | $start${real:+ ($real)} | $mode $row"
  done
done
