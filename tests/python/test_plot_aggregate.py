#!/usr/bin/python3
"""Self-checking test of python/plot_aggregate.py (plain script, no pytest).

Run: /usr/bin/python3 tests/python/test_plot_aggregate.py
Builds a synthetic ensemble aggregate (two sweep points of different N, a
band width table), runs the plotter and checks its PNG files, its output and
its exit codes. Exits nonzero at the first failure.
"""
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(REPO, "python", "plot_aggregate.py")
PYTHON = "/usr/bin/python3"
QUANTITIES = ["q", "epsv", "z", "xs", "ec", "f2"]


def check(condition, message):
    if not condition:
        print(f"FAIL: {message}", file=sys.stderr)
        sys.exit(1)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    check(head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG")
    return struct.unpack(">II", head[16:24])


def write_point(d, n, scale):
    os.makedirs(d, exist_ok=True)
    cols = ["eps2", "samples"] + [f"{q}_{s}" for q in QUANTITIES for s in ("mean", "rms")]
    with open(os.path.join(d, "stage1_src.csv"), "w") as f:
        f.write(",".join(cols) + "\n")
        for i in range(21):
            e = 1e-3 * i
            vals = [e, 4]
            for q in QUANTITIES:
                vals += [scale * e, 0.1 * scale * e]
            f.write(",".join(repr(float(v)) for v in vals) + "\n")


def main():
    root = tempfile.mkdtemp(prefix="grains_test_plot_aggregate_")
    try:
        agg = os.path.join(root, "aggregate")
        write_point(os.path.join(agg, "p00"), 100, 1.0)
        write_point(os.path.join(agg, "p01"), 400, 2.0)
        with open(os.path.join(agg, "band_width.csv"), "w") as f:
            f.write("point,n,samples,band_width\np00,100,4,0.02\np01,400,4,0.01\n")
        with open(os.path.join(root, "ensemble.json"), "w") as f:
            json.dump({"sweep": [{"point": 0, "sample.n": "100"}, {"point": 1, "sample.n": "400"}]}, f)
        r = subprocess.run([PYTHON, SCRIPT, root, "--dpi", "50"], capture_output=True, text=True)
        check(r.returncode == 0, f"plotter failed: {r.stderr}")
        png = os.path.join(agg, "stage1_src.png")
        check(os.path.exists(png), "no stage1_src.png")
        check(r.stdout.strip() == png, f"printed {r.stdout!r}, expected the path")
        w, h = png_size(png)
        check((w, h) == (500, 210), f"size {w}x{h} at dpi 50")
        # Without an aggregate: exit code 2 and a message, no file.
        empty = os.path.join(root, "empty")
        os.makedirs(empty)
        r = subprocess.run([PYTHON, SCRIPT, empty], capture_output=True, text=True)
        check(r.returncode == 2 and "no aggregate tables" in r.stderr, f"empty: {r.returncode} {r.stderr}")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print("test_plot_aggregate: ok")


if __name__ == "__main__":
    main()
