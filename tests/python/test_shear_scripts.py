#!/usr/bin/python3
"""Self-checking test of the shear pictures and tables (plain script, no pytest).

Run: /usr/bin/python3 tests/python/test_shear_scripts.py
- python/plot_stage.py draws stage<k>_shear.png of a shear stage from
  shear.csv (and nothing for a run without shear.csv rows);
- examples/shear/mu_of_i.py averages mu_eff and I over the steady rows
  (gamma >= --from) of each sample, then over the samples of each sweep
  point (mean and r.m.s.), prints the table and draws the picture; exit 2
  without samples.
Exits nonzero at the first failure.
"""
import json
import os
import struct
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PLOT = os.path.join(REPO, "python", "plot_stage.py")
MU = os.path.join(REPO, "examples", "shear", "mu_of_i.py")
PYTHON = "/usr/bin/python3"


def check(condition, message):
    if not condition:
        print(f"FAIL: {message}", file=sys.stderr)
        sys.exit(1)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    check(head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG")
    return struct.unpack(">II", head[16:24])


def write_shear(path, stage, rows):
    """shear.csv rows (gamma, mu_eff, phi, inertial) of one stage."""
    with open(path, "a") as f:
        if f.tell() == 0:
            f.write("stage,step,t,eps1,eps2,epsv,q,phi,sigma2,sigma12,gamma,mu_eff,inertial,tilt,shear_rate\n")
        for k, (g, mu, phi, i) in enumerate(rows):
            f.write(f"{stage},{k},{0.1 * k},0,0,0,0,{phi},1.0,{-mu},{g},{mu},{i},{g * 10},0.001\n")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        run = os.path.join(tmp, "run")
        os.makedirs(run)
        with open(os.path.join(run, "series.csv"), "w") as f:
            f.write("stage,step,t,eps1,eps2,epsv,q\n1,0,0,0,0,0,0\n1,1,1,0,0,0,0\n")
        write_shear(os.path.join(run, "shear.csv"), 1,
                    [(0.01 * k, 0.3 + 0.01 * (k % 3), 0.81, 8e-4) for k in range(50)])
        with open(os.path.join(run, "summary.json"), "w") as f:
            json.dump({"n": 400, "kappa": 1e4, "stages": [{"index": 1, "kind": "shear"}]}, f)
        r = subprocess.run([PYTHON, PLOT, run], capture_output=True, text=True)
        check(r.returncode == 0, f"plot_stage failed: {r.stderr}")
        out = os.path.join(run, "stage1_shear.png")
        check(os.path.isfile(out), "no stage1_shear.png")
        check(png_size(out) == (960, 960), f"size {png_size(out)}")
        check(out in r.stdout, r.stdout)
        os.remove(os.path.join(run, "shear.csv"))
        os.remove(out)
        r = subprocess.run([PYTHON, PLOT, run], capture_output=True, text=True)
        check(r.returncode == 0 and not os.path.exists(out), "a shear stage without rows was drawn")
        check("no rows in shear.csv" in r.stderr, r.stderr)

        ens = os.path.join(tmp, "ens")
        r = subprocess.run([PYTHON, MU, ens], capture_output=True, text=True)
        check(r.returncode == 2, f"exit {r.returncode} without samples")
        # Point 0: two samples, steady mu 0.3 and 0.4 (the rows before gamma
        # 0.2 at mu 5, which --from leaves out); point 1: one sample, 0.5.
        for name, mu, i in (("p0_000", 0.3, 1e-3), ("p0_001", 0.4, 3e-3), ("p1_000", 0.5, 2e-2)):
            d = os.path.join(ens, "samples", name)
            os.makedirs(d)
            write_shear(os.path.join(d, "shear.csv"), 1,
                        [(0.1 * k, 5.0 if k < 2 else mu, 0.8, i) for k in range(10)])
        with open(os.path.join(ens, "ensemble.json"), "w") as f:
            json.dump({"sweep": [{"point": 0, "stage.1.shear_rate": "0.001"},
                                 {"point": 1, "stage.1.shear_rate": "0.03"}]}, f)
        pic = os.path.join(tmp, "mu.png")
        r = subprocess.run([PYTHON, MU, ens, "--out", pic], capture_output=True, text=True)
        check(r.returncode == 0, f"mu_of_i failed: {r.stderr}")
        lines = [l.split("  ") for l in r.stdout.splitlines()[1:3]]
        check(lines[0][0] == "0" and "0.001" in lines[0][1], r.stdout)
        check(abs(float(lines[0][2]) - 2e-3) < 1e-12, f"I of point 0: {lines[0]}")
        check(abs(float(lines[0][3]) - 0.35) < 1e-12, f"mu of point 0: {lines[0]}")
        check(abs(float(lines[0][4]) - 0.05) < 1e-12, f"rms of point 0: {lines[0]}")
        check(lines[0][6] == "2" and lines[1][6] == "1", r.stdout)
        check(abs(float(lines[1][3]) - 0.5) < 1e-12, f"mu of point 1: {lines[1]}")
        check(os.path.isfile(pic) and png_size(pic)[0] > 300, "no picture")
    print("test_shear_scripts: all checks passed")


if __name__ == "__main__":
    main()
