#!/usr/bin/python3
"""Precision and recall of the top place-recognition candidate over a sweep of score thresholds.

Reads CSV files written by `place_bench pr` (one line per query keyframe: its top candidate, the
candidate's raw and normalised scores, whether it is a true revisit, and whether the database held
any true revisit at all), prints a markdown table per file and draws one precision-recall plot.

  precision(t) = correct top candidates with score >= t / queries whose top candidate has score >= t
  recall(t)    = correct top candidates with score >= t / queries with a true revisit in the database

usage: place_pr.py --out PNG [--score raw|normalised] [--title TEXT] LABEL=CSV [LABEL=CSV ...]
"""
import argparse
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    rows, meta = [], ""
    with open(path) as f:
        first = f.readline()
        if first.startswith("#"):
            meta = first[1:].strip()
        else:
            f.seek(0)
        for r in csv.DictReader(f):
            rows.append(r)
    return meta, rows


def sweep(rows, key):
    scores = sorted({float(r[key]) for r in rows if int(r["candidate"]) >= 0})
    n_pos = sum(int(r["has_revisit"]) for r in rows)
    curve = []
    for t in [0.0] + scores:
        sel = [r for r in rows if int(r["candidate"]) >= 0 and float(r[key]) >= t]
        tp = sum(int(r["true_positive"]) for r in sel)
        p = tp / len(sel) if sel else 1.0
        rec = tp / n_pos if n_pos else 0.0
        curve.append((t, p, rec, len(sel), tp))
    return curve, n_pos


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--score", default="raw", choices=["raw", "normalised"])
    ap.add_argument("--title", default="Place recognition: top candidate")
    ap.add_argument("inputs", nargs="+")
    a = ap.parse_args()
    key = "score" if a.score == "raw" else "normalised"
    plt.figure(figsize=(6, 4.5))
    for item in a.inputs:
        label, _, path = item.partition("=")
        if not path:
            label, path = path or item, item
        meta, rows = read(path)
        curve, n_pos = sweep(rows, key)
        print(f"### {label}\n\n{meta}; {len(rows)} queries, {n_pos} with a true revisit; score = {a.score}\n")
        print("| threshold | candidates kept | correct | precision | recall |")
        print("|---:|---:|---:|---:|---:|")
        best_r_at_p1 = max([r for t, p, r, n, tp in curve if p >= 0.999] + [0.0])
        best_r_at_p09 = max([r for t, p, r, n, tp in curve if p >= 0.9] + [0.0])
        # A readable subset of the thresholds: ~10 evenly spaced rows of the sweep.
        step = max(1, len(curve) // 10)
        shown = curve[::step] + ([curve[-1]] if (len(curve) - 1) % step else [])
        for t, p, r, n, tp in shown:
            print(f"| {t:.3f} | {n} | {tp} | {p:.3f} | {r:.3f} |")
        print(f"\nrecall at precision 1.0: {best_r_at_p1:.3f}; at precision >= 0.9: {best_r_at_p09:.3f}\n")
        plt.plot([c[2] for c in curve], [c[1] for c in curve], marker=".", label=label)
    plt.xlabel("recall")
    plt.ylabel("precision")
    plt.xlim(0, 1.02)
    plt.ylim(0, 1.02)
    plt.grid(True, alpha=0.3)
    plt.title(a.title)
    plt.legend(loc="lower left", fontsize=8)
    plt.tight_layout()
    plt.savefig(a.out, dpi=110)
    print(f"wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
