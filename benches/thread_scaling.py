#!/usr/bin/env python3
"""Thread scaling of tegula: 1 against 2 threads, interleaved, as the Markdown table of
docs/performance.md.

usage: benches/thread_scaling.py [--tegula BIN] [--rounds R] [--frames N] MODEL.obj ...

Each round runs `tegula bench MODEL --threads 1` then `--threads 2` (N frames each, 1920x1080);
the speed-up of a round is the 1-thread frame over the 2-thread frame, by median frames and by
minimum frames, and the table gives the median over rounds of each, with the medians of the
frame times. Interleaving puts both settings in the same windows of a shared host.
"""
import argparse
import json
import os
import statistics
import subprocess

HERE = os.path.dirname(os.path.abspath(__file__))


def bench(exe, model, threads, frames):
    p = subprocess.run([exe, "bench", model, "--threads", str(threads), "--frames", str(frames)],
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("models", nargs="+")
    ap.add_argument("--tegula", default=os.path.join(HERE, "..", "target", "release", "tegula"))
    ap.add_argument("--rounds", type=int, default=11)
    ap.add_argument("--frames", type=int, default=20)
    a = ap.parse_args()
    rows = []
    for m in a.models:
        by_median, by_min, one, two = [], [], [], []
        for _ in range(a.rounds):
            j1 = bench(a.tegula, m, 1, a.frames)
            j2 = bench(a.tegula, m, 2, a.frames)
            by_median.append(j1["median_ms"] / j2["median_ms"])
            by_min.append(j1["min_ms"] / j2["min_ms"])
            one.append(j1["median_ms"])
            two.append(j2["median_ms"])
        name = os.path.splitext(os.path.basename(m))[0]
        rows.append(f"| {name} | {statistics.median(by_median):.2f}× | "
                    f"{statistics.median(by_min):.2f}× | {statistics.median(one):.2f} → "
                    f"{statistics.median(two):.2f} ms |")
    print(f"1 → 2 threads, interleaved (`tegula bench --threads 1` and `--threads 2`, "
          f"`--frames {a.frames}`, {a.rounds} rounds, medians of the per-round ratios), "
          f"reproduced by `python3 benches/thread_scaling.py MODEL.obj ...`:\n")
    print("| scene | by median frames | by minimum frames | median frame, 1 → 2 threads |")
    print("|---|---:|---:|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
