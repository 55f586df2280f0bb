#!/usr/bin/env python3
"""Markdown tables of the peer comparison, from the JSON that benches/peers.py writes.

usage: benches/perf_tables.py RUN.json [RUN.json ...] [--host TEXT] [--date YYYY-MM-DD]
                              [--write] [--readme FILE] [--doc FILE]

Each RUN.json is one run of benches/peers.py (one thread setting), an object:

    {
      "date": "2026-12-21",                      # when the run ended (local date)
      "host": "2 vCPUs of an AMD EPYC (Zen 3) under KVM, AVX2, no AVX-512",
      "command": "python3 benches/peers.py --rounds 3 --frames 30",
      "size": "1920x1080",
      "threads": 2,                              # tegula's and llvmpipe's workers
      "one_core": false,                         # true: everything pinned to CPU 0, 1 thread
      "rounds": 3, "frames": 30,
      "scenes": [
        {"name": "cube", "tris": 12,
         "ms": {"tegula": 0.79, "llvmpipe": 3.97, "euc": 38.74},      # best of the rounds' medians
         "rss_mib": {"tegula": 12, "llvmpipe": 99, "euc": 18}},       # peak RSS of the process
        ...
      ]
    }

A renderer that failed or was skipped has null (or no entry) in "ms" and "rss_mib". A file may
also hold JSON lines, one such object per line; each line is then one run.

Without --write the tables are printed. With --write the blocks between the markers

    <!-- perf-table:NAME -->
    ...
    <!-- /perf-table:NAME -->

are replaced in --doc (default docs/performance.md) and --readme (default README.md). NAME is
`threads-T` or `one-core` for the full table of a run in the doc, and `readme` for the short
table in the README (from the first run that is not --one-core).
"""
import argparse
import json
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PEERS = ("llvmpipe", "euc")


def load_runs(paths):
    runs = []
    for p in paths:
        with open(p) as fh:
            text = fh.read()
        try:
            runs.append(json.loads(text))
        except json.JSONDecodeError:
            runs += [json.loads(line) for line in text.splitlines() if line.strip()]
    for r in runs:
        if "scenes" not in r:
            sys.exit(f"perf_tables: a run without \"scenes\" in {', '.join(paths)}")
    return runs


def ms(v):
    return f"{v:.2f}" if v else "—"


def ratio(s):
    """tegula's time over the faster peer's; None when either is missing."""
    t = s.get("ms", {}).get("tegula")
    peers = [s["ms"][k] for k in PEERS if s.get("ms", {}).get(k)]
    return t / min(peers) if t and peers else None


def mode(run):
    if run.get("one_core"):
        return "one core (`taskset -c 0`), 1 thread"
    return f"{run.get('threads', '?')} threads (euc: 1)"


def caption(run, host, date):
    host = host or run.get("host", "host not recorded")
    date = date or run.get("date", "date not recorded")
    lines = [f"SCENE_SPEC scene, {run.get('size', '1920x1080')}, {mode(run)}; best of "
             f"{run.get('rounds', '?')} interleaved rounds, median of {run.get('frames', '?')} "
             f"frames each. {host}, {date}."]
    if run.get("command"):
        lines.append(f"Reproduce: `{run['command']}`.")
    return " ".join(lines)


def summary(run):
    """One line over the run: on how many scenes tegula is ahead of both peers, and its
    largest and median ratio to the faster peer."""
    rs = sorted((r, s["name"]) for s in run["scenes"] if (r := ratio(s)) is not None)
    if not rs:
        return "No scene has both tegula's and a peer's time."
    ahead = sum(r < 1 for r, _ in rs)
    worst, name = rs[-1]
    median = rs[len(rs) // 2][0] if len(rs) % 2 else (rs[len(rs) // 2 - 1][0] + rs[len(rs) // 2][0]) / 2
    return (f"tegula is ahead of both peers on {ahead} of {len(rs)} scenes; its time over the "
            f"faster peer's is at most {worst:.2f} ({name}), median {median:.2f}.")


def full_table(run, host=None, date=None):
    out = [caption(run, host, date), "",
           "| scene | tris | tegula ms | llvmpipe ms | euc ms | tegula / faster peer | tegula Mtris/s "
           "| peak RSS MiB (tegula / llvmpipe / euc) |",
           "|---|---:|---:|---:|---:|---:|---:|---|"]
    for s in run["scenes"]:
        t = s.get("ms", {})
        rss = s.get("rss_mib", {})
        r = ratio(s)
        tris = s.get("tris")
        mt = f"{tris / t['tegula'] / 1e3:.1f}" if tris is not None and t.get("tegula") else "—"
        mem = " / ".join(f"{rss[k]:.0f}" if rss.get(k) else "—" for k in ("tegula",) + PEERS)
        count = f"{tris:,}" if tris is not None else "—"
        out.append(f"| {s['name']} | {count} | {ms(t.get('tegula'))} | {ms(t.get('llvmpipe'))} | "
                   f"{ms(t.get('euc'))} | {f'{r:.2f}' if r else '—'} | {mt} | {mem} |")
    out += ["", summary(run)]
    return "\n".join(out)


def readme_table(run, host=None, date=None):
    out = [caption(run, host, date), "",
           "| scene | triangles | tegula ms | llvmpipe ms | euc ms | tegula / faster peer |",
           "|---|---:|---:|---:|---:|---:|"]
    for s in run["scenes"]:
        t = s.get("ms", {})
        r = ratio(s)
        tris = f"{s['tris']:,}" if s.get("tris") is not None else "—"
        out.append(f"| {s['name']} | {tris} | {ms(t.get('tegula'))} | {ms(t.get('llvmpipe'))} | "
                   f"{ms(t.get('euc'))} | {f'{r:.2f}' if r else '—'} |")
    out += ["", summary(run)]
    return "\n".join(out)


def block_name(run):
    return "one-core" if run.get("one_core") else f"threads-{run.get('threads', '?')}"


def replace_block(path, name, body):
    """Replaces the text between the markers of `name` in `path`; False if they are missing."""
    with open(path) as fh:
        text = fh.read()
    pat = re.compile(rf"(<!-- perf-table:{re.escape(name)} -->\n).*?(<!-- /perf-table:{re.escape(name)} -->)",
                     re.S)
    if not pat.search(text):
        return False
    text = pat.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text, count=1)
    with open(path, "w") as fh:
        fh.write(text)
    return True


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="JSON files written by benches/peers.py")
    ap.add_argument("--host", help="host description (overrides the JSON's)")
    ap.add_argument("--date", help="date (overrides the JSON's)")
    ap.add_argument("--write", action="store_true", help="replace the marked blocks in --doc and --readme")
    ap.add_argument("--doc", default=os.path.join(ROOT, "docs", "performance.md"))
    ap.add_argument("--readme", default=os.path.join(ROOT, "README.md"))
    a = ap.parse_args()
    runs = load_runs(a.runs)
    blocks = [(a.doc, block_name(r), full_table(r, a.host, a.date)) for r in runs]
    main_run = next((r for r in runs if not r.get("one_core")), None)
    if main_run:
        blocks.append((a.readme, "readme", readme_table(main_run, a.host, a.date)))
    if not a.write:
        for path, name, body in blocks:
            print(f"<!-- perf-table:{name} ({os.path.relpath(path, ROOT)}) -->\n{body}\n")
        return
    missing = [f"{path}: {name}" for path, name, body in blocks if not replace_block(path, name, body)]
    if missing:
        sys.exit("perf_tables: no markers for " + "; ".join(missing))


if __name__ == "__main__":
    main()
