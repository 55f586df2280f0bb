#!/usr/bin/env python3
"""The peer comparison in one command: tegula against Mesa llvmpipe and the Rust crate euc on the
SCENE_SPEC scene (../shared/peers/SCENE_SPEC.md), every model of ../shared/models plus the generated
meshes, interleaved, with peak RSS.

usage: benches/peers.py [--threads T] [--one-core] [--frames N] [--rounds R] [--size WxH]
                        [--only NAME[,NAME...]] [--json FILE] [--host TEXT] [MODEL.obj ...]

* Builds what is missing: tegula (cargo build --release), the llvmpipe harness
  (../shared/peers/llvmpipe/build.sh), the Rust peers (cargo build in ../shared/peers/rust) and the
  generated meshes (../shared/peers/meshes/gen_all.sh). Outputs go to $PEERS_WORK (/tmp/tegula-peers).
* Each round runs tegula, llvmpipe and euc on a scene back to back; the reported time of each is
  the best of the rounds' medians (each median over --frames frames), so all three were measured
  in the same window. tegula and llvmpipe use --threads workers (LP_NUM_THREADS); euc is
  single-threaded. --one-core pins everything to CPU 0 and uses one thread (llvmpipe:
  LP_NUM_THREADS=0, everything on the calling thread, and 1; the faster counts).
* Peak RSS comes from /usr/bin/time (maximum resident set size of the whole process).
* --json FILE writes the run as one JSON object (the format benches/perf_tables.py reads, which
  turns runs into the Markdown tables of docs/performance.md and the README); without it the
  object is printed on stdout. Per-scene lines go to stderr as the run goes.
"""
import argparse
import datetime
import platform
import json
import os
import re
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
WORK = os.environ.get("PEERS_WORK", "/tmp/tegula-peers")

MODELS = [
    ("cube", "cube/cube.obj"),
    ("cornell_box", "cornell_box/CornellBox-Original.obj"),
    ("cornell_box_sphere", "cornell_box_sphere/CornellBox-Sphere.obj"),
    ("transparency_d_tr", "transparency_d_tr/tr-and-d-issue-43.obj"),
    ("suzanne", "suzanne/suzanne.obj"),
    ("spider", "spider/spider.obj"),
    ("spot", "spot/cow.obj"),
    ("teapot", "teapot/teapot.obj"),
    ("stanford_bunny", "stanford_bunny/stanford-bunny.obj"),
    ("nefertiti", "nefertiti/nefertiti.obj"),
    ("armadillo", "armadillo/armadillo.obj"),
    ("classroom", "classroom/classroom.obj"),
    ("living_room", "living_room/living_room.obj"),
]
MESHES = ["sphere_10k", "sphere_100k", "sphere_1m", "grid_10k", "grid_100k", "grid_1m"]


def run(cmd, env=None, pin=False):
    """Runs a renderer; returns (json of its last stdout line, peak RSS in MiB)."""
    full = ["/usr/bin/time", "-f", "RSS_KB=%M"] + cmd
    if pin:
        full = ["taskset", "-c", "0"] + full
    p = subprocess.run(full, capture_output=True, text=True, env={**os.environ, **(env or {})})
    if p.returncode != 0:
        sys.stderr.write(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}\n")
        return None, None
    m = re.search(r"RSS_KB=(\d+)", p.stderr)
    rss = int(m.group(1)) / 1024 if m else float("nan")
    return json.loads(p.stdout.strip().splitlines()[-1]), rss


def build():
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    if not os.access(os.path.join(WORK, "llvmpipe", "lp_bench"), os.X_OK):
        subprocess.run([os.path.join(SHARED, "peers", "llvmpipe", "build.sh")], check=True)
    euc = os.path.join(WORK, "rust-target", "release", "peer-euc")
    if not os.access(euc, os.X_OK):
        subprocess.run(["cargo", "build", "--release", "--locked", "--manifest-path",
                        os.path.join(SHARED, "peers", "rust", "Cargo.toml"),
                        "--target-dir", os.path.join(WORK, "rust-target")], check=True)
    if not all(os.path.exists(os.path.join(WORK, "meshes", m + ".obj")) for m in MESHES):
        subprocess.run([os.path.join(SHARED, "peers", "meshes", "gen_all.sh")], check=True)
    return os.path.join(ROOT, "target", "release", "tegula"), euc


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--one-core", action="store_true")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--only", default="")
    ap.add_argument("--no-euc", action="store_true")
    ap.add_argument("--json", help="write the run's JSON object here (default: stdout)")
    ap.add_argument("--host", default="", help="the host, as the tables should name it")
    ap.add_argument("models", nargs="*")
    a = ap.parse_args()
    w, h = a.size.split("x")
    tegula, euc = build()
    scenes = [(os.path.splitext(os.path.basename(m))[0], m) for m in a.models]
    if not scenes:
        scenes = [(n, os.path.join(SHARED, "models", p)) for n, p in MODELS]
        scenes += [(m, os.path.join(WORK, "meshes", m + ".obj")) for m in MESHES]
    if a.only:
        keep = set(a.only.split(","))
        scenes = [s for s in scenes if s[0] in keep]
    threads = 1 if a.one_core else a.threads
    lp_run = os.path.join(SHARED, "peers", "llvmpipe", "run.sh")
    rows = []
    for name, path in scenes:
        best = {"tegula": None, "llvmpipe": None, "euc": None}
        rss = {}
        tris = None
        for _ in range(a.rounds):
            common = ["--frames", str(a.frames)]
            j, r = run([tegula, "bench", path, "--width", w, "--height", h, "--threads", str(threads)] + common, pin=a.one_core)
            if j:
                tris = j["tris"]
                best["tegula"] = min(best["tegula"] or 1e18, j["median_ms"])
                rss["tegula"] = max(rss.get("tegula", 0), r)
            lp_threads = ["0", "1"] if a.one_core else [str(threads)]
            for lt in lp_threads:
                j, r = run([lp_run, path, w, h, str(a.frames), lt, "-"], pin=a.one_core)
                if j:
                    best["llvmpipe"] = min(best["llvmpipe"] or 1e18, j["median_ms"])
                    rss["llvmpipe"] = max(rss.get("llvmpipe", 0), r)
            if not a.no_euc:
                j, r = run([euc, path, "--width", w, "--height", h, "--frames", str(a.frames)], pin=a.one_core)
                if j:
                    best["euc"] = min(best["euc"] or 1e18, j["median_ms"])
                    rss["euc"] = max(rss.get("euc", 0), r)
        peers = [v for k, v in best.items() if k != "tegula" and v]
        ratio = best["tegula"] / min(peers) if best["tegula"] and peers else float("nan")
        rows.append((name, tris, best, ratio, rss))
        f = lambda v: f"{v:.2f}" if v else "—"
        print(f"{name}: tris={tris} tegula={f(best['tegula'])} llvmpipe={f(best['llvmpipe'])} euc={f(best['euc'])} "
              f"ratio={ratio:.3f} rss(MiB) tegula={rss.get('tegula', 0):.0f} llvmpipe={rss.get('llvmpipe', 0):.0f} euc={rss.get('euc', 0):.0f}",
              file=sys.stderr, flush=True)
    run_json = {
        "date": datetime.date.today().isoformat(),
        "host": a.host or host_description(),
        "command": " ".join(["python3", "benches/peers.py"] + measuring_args(sys.argv[1:])),
        "size": a.size,
        "threads": threads,
        "one_core": a.one_core,
        "rounds": a.rounds,
        "frames": a.frames,
        "scenes": [
            {"name": name, "tris": tris, "ms": best, "rss_mib": {k: round(v, 1) for k, v in rss.items()}}
            for name, tris, best, ratio, rss in rows
        ],
    }
    text = json.dumps(run_json, indent=1) + "\n"
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)


def measuring_args(argv):
    """The arguments that decide what is measured: argv without --json and --host (where the
    run is written and how the host is named)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in ("--json", "--host"):
            skip = True
        elif not arg.startswith(("--json=", "--host=")):
            out.append(arg)
    return out


def host_description():
    """CPU model and count, from /proc/cpuinfo where there is one."""
    model, n = platform.processor() or platform.machine(), os.cpu_count()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{n} CPUs, {model}"

if __name__ == "__main__":
    main()
