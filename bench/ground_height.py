#!/usr/bin/python3
"""Scale drift without ground truth, for a camera at a fixed height above a road (KITTI).

For every keyframe of a `dsmloop run` result (keyframes.txt, map.ply), the map points below the
camera's horizon are fitted with a plane (RANSAC, normal within 25 degrees of the camera's y axis)
and the camera's distance to it is its height in the map's units. A monocular map's scale is that
height over the true one (1.65 m on KITTI), so its change between parts of the run is the scale
drift, measured from the images alone.

    bench/ground_height.py RUN_DIR [--parts N] [--height M]

Prints the median height per part of the run (N parts by keyframe timestamp, default 4) and, with
--height, the map's scale (true metres per map unit) per part.
"""
import argparse
import sys

import numpy as np


def quat_to_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_ply_points(path):
    with open(path) as f:
        lines = f.read().split('\n')
    if not lines or lines[0] != 'ply' or 'format ascii 1.0' not in lines[1]:
        sys.exit('ground_height: %s is not an ASCII PLY file' % path)
    end = lines.index('end_header')
    pts = [[float(v) for v in l.split()[:3]] for l in lines[end + 1:] if l.strip()]
    return np.array(pts).reshape(-1, 3)


def camera_height(X, rng):
    """Height of the camera above the plane of the points X (camera frame, y down), or None."""
    ahead = X[(X[:, 2] > 0) & (X[:, 1] > 0)]
    if len(ahead) < 50:
        return None
    below = np.arctan2(ahead[:, 1], ahead[:, 2]) > np.radians(8)  # well below the horizon
    c = ahead[below & (np.abs(ahead[:, 0]) < 0.6 * ahead[:, 2])]
    if len(c) < 30:
        return None
    best = (0, None)
    for _ in range(300):
        s = c[rng.choice(len(c), 3, replace=False)]
        n = np.cross(s[1] - s[0], s[2] - s[0])
        nn = np.linalg.norm(n)
        if nn < 1e-12:
            continue
        n /= nn
        if abs(n[1]) < 0.9:
            continue
        h = abs(n @ s[0])
        inliers = int((np.abs(c @ n - n @ s[0]) < 0.05 * h).sum())
        if inliers > best[0]:
            best = (inliers, h)
    return best[1] if best[0] >= 20 else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('run_dir')
    ap.add_argument('--parts', type=int, default=4)
    ap.add_argument('--height', type=float, default=0.0, help='true camera height in metres (KITTI: 1.65)')
    a = ap.parse_args()
    if a.parts < 1:
        sys.exit('ground_height: --parts must be >= 1')
    try:
        kf = np.loadtxt(a.run_dir + '/keyframes.txt', ndmin=2)
        P = read_ply_points(a.run_dir + '/map.ply')
    except OSError as e:
        sys.exit('ground_height: %s' % e)
    if len(kf) == 0 or len(P) == 0:
        sys.exit('ground_height: no keyframes or no map points in %s' % a.run_dir)
    rng = np.random.default_rng(0)
    rows = []
    for k in kf:
        R = quat_to_matrix(k[4:8])
        h = camera_height((P - k[1:4]) @ R, rng)
        if h is not None:
            rows.append((k[0], h))
    if not rows:
        sys.exit('ground_height: no keyframe has a ground plane below it')
    rows = np.array(rows)
    t0, t1 = kf[:, 0].min(), kf[:, 0].max()
    edges = np.linspace(t0, t1, a.parts + 1)
    print('| part | time [s] | keyframes with a plane | median height [map units] | relative to part 1 |%s' %
          (' scale [m / unit] |' if a.height > 0 else ''))
    print('|---|---|---|---|---|%s' % ('---|' if a.height > 0 else ''))
    first = None
    for i in range(a.parts):
        sel = (rows[:, 0] >= edges[i]) & (rows[:, 0] <= edges[i + 1])
        if not sel.any():
            print('| %d | %.1f-%.1f | 0 | - | - |%s' % (i + 1, edges[i], edges[i + 1], ' - |' if a.height > 0 else ''))
            continue
        m = float(np.median(rows[sel, 1]))
        first = first or m
        extra = ' %.3f |' % (a.height / m) if a.height > 0 else ''
        print('| %d | %.1f-%.1f | %d | %.4f | %.3f |%s' % (i + 1, edges[i], edges[i + 1], sel.sum(), m, m / first, extra))


if __name__ == '__main__':
    main()
