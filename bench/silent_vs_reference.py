#!/usr/bin/python3
"""Are a run's silent failures frames posed wrong against their reference keyframe, or keyframes
that are wrong themselves? For every posed frame of RUN (a `dsmloop run` output folder with
trajectory.txt, keyframes.txt, tracking.csv and run.json with `silent_failures`), the rotation of
the frame relative to its reference keyframe (tracking.csv's ref_keyframe: keyframe ids count the
keyframes in the order they were made, which is keyframes.txt's time order) against the ground
truth's; printed for the silent-failure frames and for the others.

usage: bench/silent_vs_reference.py RUN GROUNDTRUTH_TUM      (numpy)
"""
import json, sys
import numpy as np
R, G = sys.argv[1], sys.argv[2]
def q2R(q):
    x,y,z,w = q
    return np.array([[1-2*(y*y+z*z),2*(x*y-z*w),2*(x*z+y*w)],[2*(x*y+z*w),1-2*(x*x+z*z),2*(y*z-x*w)],[2*(x*z-y*w),2*(y*z+x*w),1-2*(x*x+y*y)]])
def load(p):
    d={}
    for l in open(p):
        if l.startswith('#') or not l.strip(): continue
        v=[float(a) for a in l.split()]
        d[round(v[0],4)] = (np.array(v[1:4]), q2R(v[4:8]))
    return d
est = load(R+'/trajectory.txt'); gt = load(G); kf = load(R+'/keyframes.txt')
kft = sorted(kf.keys())
rows = [l.rstrip("\n").split(",") for l in open(R + "/tracking.csv") if not l.startswith("#")]
j = json.load(open(R+'/run.json')); sf = j['silent_failures']
bad = set(round(f['t_s'],4) for f in sf['frames'])
def rotang(Ra, Rb):
    c = (np.trace(Ra.T @ Rb) - 1)/2
    return np.degrees(np.arccos(np.clip(c,-1,1)))
def near(d, t):
    k = min(d.keys(), key=lambda a: abs(a-t)); return d[k] if abs(k-t) < 0.01 else None
out_bad, out_good = [], []
for r in rows:
    if r[2] != '1' or r[4] == '': continue
    t = round(float(r[1]),4); ref = int(r[4])
    if ref >= len(kft): continue
    tr = kft[ref]
    e, g, ek, gk = near(est,t), near(gt,t), near(est,tr), near(gt,tr)
    if None in (e,g,ek,gk): continue
    # relative rotation cam->ref
    Re = ek[1].T @ e[1]; Rg = gk[1].T @ g[1]
    err = rotang(Re, Rg)
    # keyframe's own absolute-ish error: not aligned; skip
    (out_bad if t in bad else out_good).append(err)
print("frames vs their ref keyframe, rotation error [deg]: silent-failure frames n=%d median %.3f max %.3f | others n=%d median %.3f p95 %.3f max %.3f" % (
   len(out_bad), np.median(out_bad) if out_bad else -1, max(out_bad) if out_bad else -1, len(out_good), np.median(out_good), np.percentile(out_good,95), max(out_good)))
