#!/usr/bin/env python3
"""The held sigma_12 = 0 (tilt = "auto") against the rectangle (tilt = "fixed")
on the same seeds: run.sh's four ensembles, compared sample by sample and in
the mean against the sample-to-sample scatter (docs/reproduction.md, "The
residual shear stress of a rectangular cell").

    compare.py DIR [--out tilt.png]

DIR holds src_auto, src_fixed, sic_auto, sic_fixed (grains ensemble outputs).
Prints the table of docs/reproduction.md and draws q(eps_2) of both settings.
"""
import argparse
import csv
import math
import os
import sys


def rows(path):
    with open(path, newline="") as f:
        return [{k: float(v) if v not in ("", "nan") else math.nan for k, v in r.items()}
                for r in csv.DictReader(f)]


def samples(ens):
    d = os.path.join(ens, "samples")
    return sorted(os.path.join(d, s) for s in os.listdir(d) if os.path.isdir(os.path.join(d, s)))


def prep_end(sample):
    last = rows(os.path.join(sample, "preparation.csv"))[-1]
    return last["sigma12"] / last["p"], last["phi"], last["z"]


def mean_rms(v):
    v = [x for x in v if math.isfinite(x)]
    if not v:
        return math.nan, math.nan, 0
    m = sum(v) / len(v)
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / len(v)), len(v)


def interp(xs, ys, x):
    for k in range(1, len(xs)):
        if (xs[k - 1] - x) * (xs[k] - x) <= 0 and xs[k] != xs[k - 1]:
            w = (x - xs[k - 1]) / (xs[k] - xs[k - 1])
            return ys[k - 1] + w * (ys[k] - ys[k - 1])
    return math.nan


def fmt(m, r, n=None):
    return f"{m:.4g} ± {r:.2g}" + (f" ({n})" if n is not None else "")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    ens = {k: os.path.join(a.dir, k) for k in ("src_auto", "src_fixed", "sic_auto", "sic_fixed")}
    for k, p in ens.items():
        if not os.path.isdir(os.path.join(p, "samples")):
            sys.exit(f"compare.py: {p}: not an ensemble (run run.sh first)")

    print("| quantity | tilt = \"fixed\" (rectangle): mean ± r.m.s. | tilt = \"auto\" (sigma_12 = 0): mean ± r.m.s. "
          "| paired difference auto − fixed: mean ± standard error (samples) |")
    print("| --- | --- | --- | --- |")

    def line(name, f, g=None):
        fa = [f(s) for s in samples(ens[g + "_fixed"])] if g else None
        aa = [f(s) for s in samples(ens[g + "_auto"])] if g else None
        d = [x - y for x, y in zip(aa, fa)]
        dm, dr, k = mean_rms(d)
        se = dr / math.sqrt(k - 1) if k > 1 else math.nan
        print(f"| {name} | {fmt(*mean_rms(fa)[:2])} | {fmt(*mean_rms(aa)[:2])} | {fmt(dm, se, k)} |")

    # Preparation (the SIC ensemble's: the SRC one is the same kind).
    for g in ("sic", "src"):
        line(f"{g}: \\|sigma_12\\|/P after the preparation", lambda s: abs(prep_end(s)[0]), g)
        line(f"{g}: phi after the preparation", lambda s: prep_end(s)[1], g)
        line(f"{g}: z after the preparation", lambda s: prep_end(s)[2], g)

    # SRC: q at a few strains, its plateau, eps_v at the end.
    def src_at(e, col="q"):
        def f(s):
            r = [x for x in rows(os.path.join(s, "series.csv")) if x["stage"] == 1]
            return interp([x["eps2"] for x in r], [x[col] for x in r], e)
        return f

    for e in (0.0005, 0.002, 0.005, 0.01, 0.02):
        line(f"src: q at eps_2 = {e:g}", src_at(e), "src")

    def plateau(s):
        r = [x for x in rows(os.path.join(s, "series.csv")) if x["stage"] == 1 and x["eps2"] >= 0.005]
        return sum(x["q"] for x in r) / len(r)

    line("src: mean q over eps_2 = 0.005-0.02", plateau, "src")
    line("src: eps_v at eps_2 = 0.02", src_at(0.02, "epsv"), "src")

    # SIC: eps_2 at given targets, the last q in equilibrium.
    def sic_at(q):
        def f(s):
            r = rows(os.path.join(s, "states.csv"))
            hit = [x for x in r if abs(x["q_target"] - q) < 1e-9]
            return hit[0]["eps2"] if hit else math.nan
        return f

    def last_q(s):
        r = rows(os.path.join(s, "states.csv"))
        return max(x["q_target"] for x in r) if r else math.nan

    def sigma12(s):
        r = rows(os.path.join(s, "states.csv"))
        return max(abs(x["sigma12"]) / x["p"] for x in r) if r else math.nan

    for q in (0.1, 0.3, 0.5, 0.7):
        line(f"sic: eps_2 at q = {q:g}", sic_at(q), "sic")
    line("sic: last q in equilibrium", last_q, "sic")
    line("sic: largest \\|sigma_12\\|/P of a state", sigma12, "sic")

    if a.out:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for k, c in (("fixed", "C0"), ("auto", "C3")):
            t = rows(os.path.join(ens["src_" + k], "aggregate", "stage1_src.csv"))
            e = [x["eps2"] for x in t]
            m = [x["q_mean"] for x in t]
            r = [x["q_rms"] for x in t]
            ax[0].plot(e, m, c, label=f'tilt = "{k}"')
            ax[0].fill_between(e, [x - y for x, y in zip(m, r)], [x + y for x, y in zip(m, r)], color=c, alpha=0.2)
            for s in samples(ens["sic_" + k]):
                st = rows(os.path.join(s, "states.csv"))
                ax[1].plot([x["eps2"] for x in st], [x["q"] for x in st], c, lw=0.8, alpha=0.7)
            ax[1].plot([], [], c, label=f'tilt = "{k}"')
        ax[0].set(xlabel="eps_2", ylabel="q", title=f"SRC, mean ± r.m.s. of {len(samples(ens['src_auto']))} samples")
        ax[0].ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        ax[1].set(xlabel="eps_2", ylabel="q", title="SIC states, each sample", xscale="log")
        ax[0].legend(loc="lower right")
        ax[1].legend(loc="upper left")
        fig.tight_layout()
        fig.savefig(a.out, dpi=110)
        print(f"figure: {a.out}")


if __name__ == "__main__":
    main()
