#!/usr/bin/python3
"""APE of each map segment of a `dsmloop run`, each aligned on its own (Sim(3), Umeyama).

A run that loses tracking re-initialises a new map with its own scale and frame; one Sim(3) over
the whole trajectory then says little. The segments are read from the run's tracking.csv: a new
segment starts at every frame posed by the initialiser ("initialisation") that follows a frame
that was not. Prints per segment: frames, ground-truth path length, APE RMSE (m) and in % of the
segment's path, the fitted scale; then the frame-weighted mean of the RMSEs.

    bench/segment_ape.py RUN_DIR GROUNDTRUTH_TUM [--min-frames 10] [--json]

(A stopgap until `dsmloop eval --per-segment`; association by exact timestamps within 1 ms.)
"""
import argparse
import json
import sys

import numpy as np


def umeyama_sim3(src, dst):
    """s, R, t minimising |dst - (s R src + t)|^2 (src, dst: N x 3)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    cov = b.T @ a / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1
    r = u @ sign @ vt
    var = (a ** 2).sum() / len(src)
    s = np.trace(np.diag(d) @ sign) / var if var > 0 else 1.0
    return s, r, mu_d - s * r @ mu_s


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("groundtruth")
    ap.add_argument("--min-frames", type=int, default=10, help="segments with fewer posed frames are listed, not scored")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    try:
        est = np.loadtxt(f"{a.run_dir}/trajectory.txt", comments="#", ndmin=2)
        gt = np.loadtxt(a.groundtruth, comments="#", ndmin=2)
        rows = [l.rstrip("\n").split(",") for l in open(f"{a.run_dir}/tracking.csv") if not l.startswith("#")]
    except (OSError, ValueError) as e:
        print(f"segment_ape: {e}", file=sys.stderr)
        return 2
    # Segment id per timestamp of the tracking log.
    seg_of, seg, prev_init = {}, -1, False
    for r in rows:
        t, tracked, hyp = float(r[1]), r[2] == "1", r[11]
        init = hyp == "initialisation"
        if init and not prev_init:
            seg += 1
        prev_init = init
        if tracked:
            seg_of[round(t * 1000)] = max(seg, 0)
    gt_at = {round(t * 1000): p for t, p in zip(gt[:, 0], gt[:, 1:4])}
    segs = {}
    for row in est:
        k = round(row[0] * 1000)
        if k in gt_at and k in seg_of:
            segs.setdefault(seg_of[k], ([], []))
            segs[seg_of[k]][0].append(row[1:4])
            segs[seg_of[k]][1].append(gt_at[k])
    out, total_n, total_w = [], 0, 0.0
    for s in sorted(segs):
        e, g = np.array(segs[s][0]), np.array(segs[s][1])
        path = float(np.linalg.norm(np.diff(g, axis=0), axis=1).sum()) if len(g) > 1 else 0.0
        item = {"segment": s, "frames": len(e), "path_m": path}
        if len(e) >= a.min_frames and path > 0:
            sc, r, t = umeyama_sim3(e, g)
            err = np.linalg.norm(g - (sc * (r @ e.T).T + t), axis=1)
            rmse = float(np.sqrt((err ** 2).mean()))
            item.update(rmse_m=rmse, pct_of_path=100 * rmse / path, scale=float(sc))
            total_n += len(e)
            total_w += len(e) * rmse
        out.append(item)
    mean = total_w / total_n if total_n else float("nan")
    if a.json:
        print(json.dumps({"segments": out, "frame_weighted_mean_rmse_m": mean}, indent=1))
        return 0
    print(f"{'segment':>7} {'frames':>7} {'path_m':>9} {'rmse_m':>9} {'%path':>7} {'scale':>9}")
    for it in out:
        if "rmse_m" in it:
            print(f"{it['segment']:>7} {it['frames']:>7} {it['path_m']:>9.1f} {it['rmse_m']:>9.3f} "
                  f"{it['pct_of_path']:>7.2f} {it['scale']:>9.4g}")
        else:
            print(f"{it['segment']:>7} {it['frames']:>7} {it['path_m']:>9.1f}   (too short to score)")
    print(f"frame-weighted mean rmse: {mean:.3f} m over {total_n} frames in {len(out)} segments")
    return 0


if __name__ == "__main__":
    sys.exit(main())
