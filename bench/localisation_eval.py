#!/usr/bin/env python3
"""Second session of a localisation pair in the first session's frame.

usage: localisation_eval.py RUN_A GT_A RUN_B GT_B
  RUN_*: run folders (trajectory.txt); GT_*: TUM ground-truth files.
Aligns run A to its ground truth once (Umeyama Sim(3), as evo_ape -as), applies that same
alignment to run B and prints JSON: A's APE, B's APE in A's frame (no alignment of its own), B's
path length and the ratio, and B's APE with an alignment of its own (what a session that is
consistent but not in the map's frame would score).
"""
import json
import sys

import numpy as np


def load(path):
    d = np.loadtxt(path, ndmin=2)
    return d[:, 0], d[:, 1:4]


def associate(t_est, t_ref, max_dt=0.01):
    pairs = []
    for i, t in enumerate(t_est):
        j = int(np.argmin(np.abs(t_ref - t)))
        if abs(t_ref[j] - t) <= max_dt:
            pairs.append((i, j))
    return pairs


def umeyama(x, y):
    """s, R, t with y ~ s R x + t."""
    mx, my = x.mean(0), y.mean(0)
    xc, yc = x - mx, y - my
    u, d, vt = np.linalg.svd(yc.T @ xc / len(x))
    w = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        w[2, 2] = -1
    r = u @ w @ vt
    s = np.trace(np.diag(d) @ w) / (xc ** 2).sum(1).mean()
    return s, r, my - s * r @ mx


def matched(run, gt):
    te, pe = load(run + "/trajectory.txt")
    tg, pg = load(gt)
    p = associate(te, tg)
    return pe[[i for i, _ in p]], pg[[j for _, j in p]], pg


def rmse(s, r, t, x, y):
    return float(np.sqrt((((s * (r @ x.T)).T + t - y) ** 2).sum(1).mean()))


def main():
    ea, ga, _ = matched(sys.argv[1], sys.argv[2])
    eb, gb, gb_all = matched(sys.argv[3], sys.argv[4])
    s, r, t = umeyama(ea, ga)
    path = float(np.linalg.norm(np.diff(gb_all, axis=0), axis=1).sum())
    ape_b = rmse(s, r, t, eb, gb) if len(eb) else float("nan")
    own = rmse(*umeyama(eb, gb), eb, gb) if len(eb) >= 3 else float("nan")
    print(json.dumps({"ape_a": rmse(s, r, t, ea, ga), "ape_b_in_a": ape_b, "path_b": path,
                      "share": ape_b / path if path > 0 else float("nan"), "ape_b_own": own, "poses_b": len(eb)}))


if __name__ == "__main__":
    main()
