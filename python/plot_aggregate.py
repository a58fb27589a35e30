#!/usr/bin/python3
"""Plots of an ensemble's aggregate (docs/model.md §9): per stage, q and eps_v against
eps_2 as mean ± r.m.s. bands, one band per sweep point; with two sizes N or
more, an inset of the band width against N with the N^-1/2 reference.

usage: plot_aggregate.py ENSEMBLE_DIR [--dpi D]

Reads ENSEMBLE_DIR/aggregate/[p<pp>/]stage<k>_<kind>.csv, band_width.csv and
ensemble.json (the sweep's values, for the legend); writes
ENSEMBLE_DIR/aggregate/stage<k>_<kind>.png and prints the paths. Uses
Debian's numpy and matplotlib (run it with /usr/bin/python3). Exit code 2 if
the directory has no aggregate.
"""
import argparse
import csv
import glob
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_table(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def point_labels(ens_dir):
    """'p00' -> 'sample.n=1024, contact.kappa=1e4' from ensemble.json."""
    try:
        with open(os.path.join(ens_dir, "ensemble.json")) as f:
            state = json.load(f)
    except (OSError, ValueError):
        return {}
    labels = {}
    points = state.get("sweep", [])
    width = max(2, len(str(len(points) - 1))) if points else 2
    for pt in points:
        p = pt["point"]
        values = ", ".join(f"{k}={v}" for k, v in pt.items() if k != "point")
        labels[f"p{p:0{width}d}"] = values
    return labels


def band_widths(agg_dir):
    path = os.path.join(agg_dir, "band_width.csv")
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        n, w = float(r["n"]), float(r["band_width"])
        if math.isfinite(n) and math.isfinite(w) and w > 0 and int(r["samples"]) > 1:
            out.append((n, w))
    return sorted(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir")
    parser.add_argument("--dpi", type=int, default=110)
    args = parser.parse_args(argv)
    agg = os.path.join(args.dir, "aggregate")
    tables = sorted(glob.glob(os.path.join(agg, "stage*_*.csv")) +
                    glob.glob(os.path.join(agg, "p*", "stage*_*.csv")))
    if not tables:
        print(f"plot_aggregate: {agg}: no aggregate tables", file=sys.stderr)
        return 2
    labels = point_labels(args.dir)
    stages = sorted({os.path.basename(t)[:-4] for t in tables})
    widths = band_widths(agg)
    for stage in stages:
        fig, (ax_q, ax_v) = plt.subplots(1, 2, figsize=(10, 4.2))
        for i, path in enumerate(t for t in tables if os.path.basename(t)[:-4] == stage):
            point = os.path.basename(os.path.dirname(path))
            point = point if point.startswith("p") else ""
            t = read_table(path)
            if not t:
                continue
            n = int(t["samples"][0])
            label = (labels.get(point, point) or "ensemble") + f" ({n} samples)"
            color = f"C{i % 10}"
            for ax, key in ((ax_q, "q"), (ax_v, "epsv")):
                m, r = t[f"{key}_mean"], t[f"{key}_rms"]
                ax.plot(t["eps2"], m, color=color, lw=1.2, label=label)
                ax.fill_between(t["eps2"], m - r, m + r, color=color, alpha=0.25, lw=0)
        ax_q.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
        ax_v.set_ylabel(r"$\varepsilon_v$")
        for ax in (ax_q, ax_v):
            ax.set_xlabel(r"$\varepsilon_2$")
            ax.grid(alpha=0.3)
        ax_q.legend(fontsize=7, loc="lower right")
        ax_q.set_title(f"{stage}: mean ± r.m.s. deviation")
        if len({n for n, _ in widths}) >= 2:
            inset = ax_v.inset_axes([0.58, 0.1, 0.38, 0.38])
            ns = np.array([n for n, _ in widths])
            ws = np.array([w for _, w in widths])
            inset.loglog(ns, ws, "o", ms=3, color="k")
            ref = ws[0] * (ns / ns[0]) ** -0.5
            inset.loglog(ns, ref, "--", lw=0.8, color="gray", label=r"$N^{-1/2}$")
            inset.minorticks_off()
            inset.set_xticks(ns, [f"{n:g}" for n in ns])
            yt = sorted({float(f"{w:.2g}") for w in ws})
            inset.set_yticks(yt, [f"{w:g}" for w in yt])
            inset.set_xlabel("N", fontsize=7)
            inset.set_ylabel("width of q", fontsize=7)
            inset.tick_params(labelsize=6)
            inset.legend(fontsize=6)
        fig.tight_layout()
        out = os.path.join(agg, f"{stage}.png")
        fig.savefig(out, dpi=args.dpi)
        plt.close(fig)
        print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
