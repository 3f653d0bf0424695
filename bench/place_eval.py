#!/usr/bin/python3
"""Reproduces the place recognition figures of docs/BENCHMARKS.md in one go.

Renders the two synthetic loop sequences with `dsmloop synth` (unless already in --work), runs
`place_bench pr` on them and on the desk sequence (when ../shared/data is present), and writes the
tables (stdout) and docs/place_pr_desk.png, docs/place_pr_synth.png via place_pr.py.

usage (from the repository root): /usr/bin/python3 bench/place_eval.py [--work out/place]
"""
import argparse
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DSMLOOP = os.path.join(ROOT, "build", "bin", "dsmloop")
BENCH = os.path.join(ROOT, "build", "bench", "place_bench")
PR = os.path.join(ROOT, "bench", "place_pr.py")
DESK = os.path.join(ROOT, "..", "shared", "data", "desk_checkerboard")

SYNTH = [  # name, scene, trajectory, frames
    ("synth_room_circle", "room", "circle", 400),
    ("synth_corridor", "corridor", "corridor_laps", 1200),
    ("synth_aliasing", "aliasing", "corridor_laps", 1200),
]


def run(cmd):
    print("$", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True, stdout=sys.stderr)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default=os.path.join(ROOT, "out", "place"))
    ap.add_argument("--vocab", default=os.path.join(ROOT, "data", "vocab", "default.dsmvoc"))
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    desk_csvs, synth_csvs = [], []
    if os.path.isdir(DESK):
        for feat, label in (("corners", "corners"), ("orb", "ORB 1000/kf")):
            csv = os.path.join(a.work, f"desk_{feat}.csv")
            run([BENCH, "pr", DESK, "--vocab", a.vocab, "--features", feat, "--out", csv,
                 "--max-dist", "0.1", "--max-angle", "15"])
            desk_csvs.append(f"{label}={csv}")
    else:
        print(f"skipping the desk sequence: {DESK} is absent", file=sys.stderr)
    for name, scene, traj, frames in SYNTH:
        d = os.path.join(a.work, name)
        if not os.path.isfile(os.path.join(d, "groundtruth_tum.txt")):
            run([DSMLOOP, "synth", "--scene", scene, "--trajectory", traj, "--frames", str(frames),
                 "--seed", "1", "--force", "--out", d])
        for feat, label in (("corners", "corners"), ("orb", "ORB")):
            csv = os.path.join(a.work, f"{name}_{feat}.csv")
            run([BENCH, "pr", d, "--vocab", a.vocab, "--features", feat, "--out", csv,
                 "--max-dist", "0.3", "--max-angle", "20"])
            synth_csvs.append(f"{scene} {traj}, {label}={csv}")
    py = sys.executable
    if desk_csvs:
        subprocess.run([py, PR, "--title", "Desk (real): top candidate, 0.1 m / 15 deg",
                        "--out", os.path.join(ROOT, "docs", "place_pr_desk.png")] + desk_csvs, check=True)
    subprocess.run([py, PR, "--title", "Synthetic loops: top candidate, 0.3 m / 20 deg",
                    "--out", os.path.join(ROOT, "docs", "place_pr_synth.png")] + synth_csvs, check=True)


if __name__ == "__main__":
    main()
