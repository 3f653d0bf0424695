#!/usr/bin/python3
"""Memory of finished runs: peak and end resident memory, keyframes, what a keyframe costs (by
part, from run.json "memory") and how resident memory grows with keyframes and with frames
(least-squares slopes over the run's memory trace, after its first quarter).

usage: bench/memory_bench.py RUN_DIR... [--plot FILE.png]
Prints one Markdown row per run."""
import json
import sys


def slope(x, y):
    n = len(x)
    if n < 2:
        return float("nan")
    mx, my = sum(x) / n, sum(y) / n
    sxx = sum((a - mx) ** 2 for a in x)
    return sum((a - mx) * (b - my) for a, b in zip(x, y)) / sxx if sxx > 0 else float("nan")


def main(argv):
    plot = None
    if "--plot" in argv:
        i = argv.index("--plot")
        plot = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    if not argv:
        sys.exit(__doc__)
    print("| run | frames | keyframes | peak [MiB] | end [MiB] | KiB / keyframe (map) | KiB / dormant keyframe | image share | MiB per 100 keyframes | MiB per 1000 frames |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    series = []
    for d in argv:
        j = json.load(open(d + "/run.json"))
        m = j.get("memory")
        if not m:
            print(f"| {d} | {j['frames']} | {j['keyframes']} | {j.get('peak_memory_mib', 0):.0f} | - | - | - | - | - | - |")
            continue
        t = m["trace"]
        q = len(t["frames"]) // 4
        f, k, r = t["frames"][q:], t["keyframes"][q:], t["rss_mib"][q:]
        parts = m["keyframes_mib"]
        img = (parts["image"] + parts["compact_image"]) / parts["total"] if parts["total"] else 0
        print(f"| {d} | {j['frames_processed'] if 'frames_processed' in j else j['frames']} | {j['keyframes']} | {m['peak_mib']:.0f} | "
              f"{m['end_mib']:.0f} | {m['kib_per_keyframe']:.0f} | {m['kib_per_dormant_keyframe']:.0f} | {img:.2f} | "
              f"{100 * slope(k, r):.1f} | {1000 * slope(f, r):.1f} |")
        series.append((d, t))
    if plot and series:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for d, t in series:
            ax[0].plot(t["frames"], t["rss_mib"], label=d.rstrip("/").split("/")[-1])
            ax[1].plot(t["keyframes"], t["rss_mib"], label=d.rstrip("/").split("/")[-1])
        ax[0].set_xlabel("frames")
        ax[1].set_xlabel("keyframes")
        for a in ax:
            a.set_ylabel("resident memory [MiB]")
            a.grid(alpha=0.3)
            a.legend()
        fig.tight_layout()
        fig.savefig(plot, dpi=90)


if __name__ == "__main__":
    main(sys.argv[1:])
