#!/usr/bin/python3
"""Checks a run's accepted loops against the ground truth and measures the recall of revisits.

usage: bench/loop_truth.py RUN_DIR GT_TUM [--max-dist M] [--max-angle DEG] [--min-gap-frames N]

A loop (row of RUN_DIR/loops.csv with accepted = 1) is false when the ground-truth camera
centres of its two keyframes are more than --max-dist apart (10 m, issue 17's rule for the street;
use about 1 m in a room), or (loops.csv with the tx ty tz columns) when its translation, scaled by
the Sim(3) alignment of the run's keyframes to the ground truth, disagrees with the ground truth's
by more than 20 % of the distance travelled from the matched keyframe to the query (issue 17's
second rule). A revisit is a keyframe (RUN_DIR/keyframes.txt) whose ground-truth pose
has an earlier one at least --min-gap-frames frames before it, within --max-dist and with viewing
directions within --max-angle; consecutive revisit keyframes form one revisit event, closed when
an accepted loop's query keyframe lies in it (or within 2 s after it). Prints one line of JSON.
"""
import json
import sys

import numpy as np


def load_tum(path):
    t, p, q = [], [], []
    for line in open(path):
        if line.startswith('#') or not line.strip():
            continue
        v = [float(x) for x in line.split()]
        t.append(v[0]); p.append(v[1:4]); q.append(v[4:8])
    return np.array(t), np.array(p), np.array(q)


def forward(q):  # camera z axis in the world (q = qx qy qz qw)
    x, y, z, w = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def rotation(q):  # q = qx qy qz qw -> camera-to-world rotation matrix
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def alignment_scale(est, ref):  # Umeyama's scale of the Sim(3) mapping est onto ref
    me, mr = est.mean(0), ref.mean(0)
    e, r = est - me, ref - mr
    u, d, vt = np.linalg.svd(r.T @ e / len(est))
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1
    return float(np.trace(np.diag(d) @ s) / (e ** 2).sum(1).mean())


def main(a):
    run, gt_path = a[0], a[1]
    opt = {'--max-dist': 10.0, '--max-angle': 30.0, '--min-gap-frames': 100}
    for i in range(2, len(a), 2):
        opt[a[i]] = float(a[i + 1])
    gt_t, gt_p, gt_q = load_tum(gt_path)

    def near(ts):
        i = np.searchsorted(gt_t, ts)
        i = np.clip(i, 1, len(gt_t) - 1)
        return np.where(np.abs(gt_t[i - 1] - ts) < np.abs(gt_t[i] - ts), i - 1, i)

    loops, trans = [], []
    for line in open(run + '/loops.csv').readlines()[1:]:
        f = line.strip().split(',')
        if len(f) >= 14 and f[12] == '1':
            loops.append((int(f[2]) * 1e-9, int(f[3]) * 1e-9))
            trans.append(np.array([float(x) for x in f[14:17]]) if len(f) >= 17 else None)
    kt, kp, _ = load_tum(run + '/keyframes.txt')
    scale = alignment_scale(kp, gt_p[near(kt)]) if len(kt) >= 3 else None
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt_p, axis=0), axis=1))])
    false, translation_checked = [], 0
    for (tq, tm), t_loop in zip(loops, trans):
        iq, im = near(np.array([tq, tm]))
        d = np.linalg.norm(gt_p[iq] - gt_p[im])
        if d > opt['--max-dist']:
            false.append({'query_t': tq, 'match_t': tm, 'gt_distance_m': round(float(d), 3)})
            continue
        if t_loop is not None and scale is not None:
            translation_checked += 1
            t_gt = rotation(gt_q[im]).T @ (gt_p[iq] - gt_p[im])
            err = np.linalg.norm(scale * t_loop - t_gt)
            path = abs(travelled[iq] - travelled[im])
            if err > 0.2 * path:
                false.append({'query_t': tq, 'match_t': tm, 'gt_distance_m': round(float(d), 3),
                              'translation_error_m': round(float(err), 3), 'travelled_m': round(float(path), 3)})
    # Revisits among the keyframes.
    ki = near(kt)
    fwd = np.array([forward(q) for q in gt_q])
    cos_max = np.cos(np.radians(opt['--max-angle']))
    gap = int(opt['--min-gap-frames'])
    revisit = []
    for k, i in zip(kt, ki):
        if i < gap:
            revisit.append(False)
            continue
        d = np.linalg.norm(gt_p[:i - gap + 1] - gt_p[i], axis=1)
        c = fwd[:i - gap + 1] @ fwd[i]
        revisit.append(bool(np.any((d <= opt['--max-dist']) & (c >= cos_max))))
    events = []
    for k, r in zip(kt, revisit):
        if r and events and k - events[-1][1] < 3.0:
            events[-1][1] = k
        elif r:
            events.append([k, k])
    closed = sum(1 for s, e in events if any(s - 0.5 <= tq <= e + 2.0 for tq, _ in loops))
    print(json.dumps({'accepted': len(loops), 'false': len(false), 'translation_checked': translation_checked, 'revisit_events': len(events), 'closed': closed,
                      'recall': round(closed / len(events), 3) if events else None, 'false_loops': false[:10]}))


if __name__ == '__main__':
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1:])
