#!/usr/bin/env python3
"""Two builds of tegula against each other: same bytes, and speed within noise.

usage: benches/compare_builds.py OLD_TEGULA NEW_TEGULA [--models DIR] [--rounds R] [--frames N]
                                 [--no-time] [MODEL.obj ...]

For a refactor, which must not change a pixel or cost time. Both binaries render every model
(the OBJ files under --models, default ../shared/models, plus any given) with each knob setting
of SETTINGS below, colour PNG and raw depth, and the outputs are compared byte for byte. Then,
unless --no-time, both run `tegula bench` on each model interleaved (old, new, old, new, ...,
R rounds of N frames) and the ratio new/old of the median frame times is printed per model
with the median over models: on a shared, noisy host only the interleaved ratio means anything.
Exits 1 if any output differs.
"""
import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
SETTINGS = [
    [],
    ["--samples", "4", "--depth", "d16"],
    ["--tile", "16", "--simd", "baseline"],
    ["--tile", "64", "--depth", "d24", "--cull-back-faces"],
    ["--shading", "forward", "--lights", "8"],
    ["--lights", "64", "--filter", "mip", "--subpixel-bits", "4"],
    ["--method", "raytrace"],
    ["--no-materials", "--depth", "d32f-rev", "--threads", "1"],
]


def render(exe, model, extra, out):
    cmd = [exe, "render", model, "-W", "640", "-H", "360", "-o", out + ".png",
           "--depth-out", out + ".depth"] + extra
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        return "exit %d: %s" % (p.returncode, p.stderr.strip()[-300:])
    return None


def same(a, b):
    with open(a, "rb") as fa, open(b, "rb") as fb:
        return fa.read() == fb.read()


def bench(exe, model, frames):
    p = subprocess.run([exe, "bench", model, "--frames", str(frames), "--warmup", "2"],
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("models", nargs="*")
    ap.add_argument("--models", dest="model_dir",
                    default=os.path.normpath(os.path.join(HERE, "..", "..", "shared", "models")))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--no-time", action="store_true")
    a = ap.parse_args()
    models = sorted(glob.glob(os.path.join(a.model_dir, "*", "*.obj"))) + a.models
    if not models:
        sys.exit("no models: give --models DIR or OBJ files")
    tmp = tempfile.mkdtemp(prefix="tegula-builds-")
    differ = 0
    for m in models:
        name = os.path.splitext(os.path.basename(m))[0]
        for k, extra in enumerate(SETTINGS):
            outs = []
            for tag, exe in (("old", a.old), ("new", a.new)):
                out = os.path.join(tmp, f"{name}-{k}-{tag}")
                err = render(exe, m, extra, out)
                outs.append((out, err))
            (o, eo), (n, en) = outs
            if eo or en:
                ok = eo == en
                what = f"both fail alike ({eo})" if ok else f"old: {eo}; new: {en}"
            else:
                ok = same(o + ".png", n + ".png") and same(o + ".depth", n + ".depth")
                what = "same bytes" if ok else "DIFFER"
            differ += not ok
            print(f"{name:24} {' '.join(extra) or 'defaults':48} {what}", flush=True)
    print(f"images: {differ} of {len(models) * len(SETTINGS)} differ")
    if not a.no_time:
        ratios = []
        for m in models:
            name = os.path.splitext(os.path.basename(m))[0]
            per = []
            for _ in range(a.rounds):
                t_old = bench(a.old, m, a.frames)["median_ms"]
                t_new = bench(a.new, m, a.frames)["median_ms"]
                per.append(t_new / t_old)
            r = statistics.median(per)
            ratios.append(r)
            print(f"{name:24} new/old {r:.3f} (rounds {', '.join(f'{x:.2f}' for x in per)})",
                  flush=True)
        print(f"median new/old over {len(ratios)} models: {statistics.median(ratios):.3f}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
