#!/usr/bin/python3
"""mu_eff against the inertial number I from an ensemble of shear runs.

Reads DIR/ensemble.json (the sweep points) and DIR/samples/p<pp>_<kkk>/shear.csv
(written by `grains ensemble` on a study whose first stage is a shear stage,
e.g. examples/shear/mu_of_i.toml); for every sample, the means of mu_eff and
of I over the rows with gamma >= --from (the steady flow); per sweep point,
the mean over its samples with the r.m.s. deviation between samples. Prints
a table (point, shear_rate, I, mu_eff, r.m.s., phi, samples) and, with
--out, draws mu_eff(I) on a log axis (PNG, SVG or PDF by the suffix).

Usage: mu_of_i.py DIR [--from GAMMA] [--out PICTURE]
Exit status: 0 on success, 2 when DIR holds no shear samples.
"""
import argparse
import csv
import glob
import json
import math
import os
import sys


def rows(path):
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--from", dest="start", type=float, default=0.2,
                    help="the steady flow from this shear strain on (default 0.2)")
    ap.add_argument("--out", help="picture of mu_eff against I")
    args = ap.parse_args(argv)
    points = {}
    for path in sorted(glob.glob(os.path.join(args.dir, "samples", "p*_*", "shear.csv"))):
        p = int(os.path.basename(os.path.dirname(path))[1:].split("_")[0])
        steady = [r for r in rows(path) if r["gamma"] >= args.start]
        if not steady:
            continue
        n = len(steady)
        points.setdefault(p, []).append((sum(r["inertial"] for r in steady) / n,
                                         sum(r["mu_eff"] for r in steady) / n,
                                         sum(r["phi"] for r in steady) / n))
    if not points:
        print(f"mu_of_i: no shear.csv with gamma >= {args.start} under {args.dir}/samples",
              file=sys.stderr)
        return 2
    values = {}
    ens = os.path.join(args.dir, "ensemble.json")
    if os.path.isfile(ens):
        with open(ens) as f:
            for pt in json.load(f).get("sweep", []):
                values[int(pt["point"])] = {k: v for k, v in pt.items() if k != "point"}
    table = []
    print("point  values  I  mu_eff  rms  phi  samples")
    for p in sorted(points):
        s = points[p]
        i = sum(x[0] for x in s) / len(s)
        mu = sum(x[1] for x in s) / len(s)
        phi = sum(x[2] for x in s) / len(s)
        rms = math.sqrt(sum((x[1] - mu) ** 2 for x in s) / len(s))
        table.append((i, mu, rms))
        print(f"{p}  {json.dumps(values.get(p, {}))}  {i:.4g}  {mu:.4f}  {rms:.4f}  {phi:.4f}  {len(s)}")
    if args.out:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        matplotlib.rcdefaults()
        plt.rcParams.update({"font.family": "DejaVu Sans", "svg.hashsalt": "grains"})
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        ax.errorbar([t[0] for t in table], [t[1] for t in table], yerr=[t[2] for t in table],
                    fmt="o-", color="C0", capsize=3)
        ax.set_xscale("log")
        ax.set_xlabel("inertial number I")
        ax.set_ylabel("μ_eff = −σ₁₂/σ₂₂ (steady flow)")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(args.out, metadata={"Software": None} if args.out.endswith(".png") else None)
        print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
