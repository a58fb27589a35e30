#!/usr/bin/env python3
"""SPEC §10, first figure: q(eps_2) of SRC for the sizes of a sweep over
sample.n (one sample each), from an ensemble directory.

usage: plot_sizes.py ENSEMBLE_DIR OUT.png    (Debian's matplotlib: /usr/bin/python3)
"""
import csv
import glob
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    ens, out = argv[1], argv[2]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, d in enumerate(sorted(glob.glob(os.path.join(ens, "samples", "*")))):
        with open(os.path.join(d, "summary.json")) as f:
            n = json.load(f)["n"]
        with open(os.path.join(d, "series.csv"), newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["stage"] == "1"]
        ax.plot([float(r["eps2"]) for r in rows], [float(r["q"]) for r in rows],
                lw=0.9, color=f"C{i}", label=f"N = {n}")
    ax.set_xlabel(r"$\varepsilon_2$")
    ax.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
    ax.set_title("SRC, mu = 0.5, kappa = 1e4, gamma = 1e-3")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv)
