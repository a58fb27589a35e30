#!/usr/bin/env python3
"""q(eps_2) of the first stage of every sample of an ensemble with a sweep
(one sample per point), one curve per point, labelled with its values (from
ensemble.json): SPEC §10's figures of the sample size and of kappa.

usage: plot_sweep.py ENSEMBLE_DIR OUT.png TITLE   (Debian's matplotlib: /usr/bin/python3)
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
    if len(argv) != 4:
        sys.exit(__doc__)
    ens, out, title = argv[1], argv[2], argv[3]
    with open(os.path.join(ens, "ensemble.json")) as f:
        state = json.load(f)
    labels = {}
    for pt in state.get("sweep", []):
        labels[pt["point"]] = ", ".join(f"{k.split('.')[-1]} = {v}" for k, v in pt.items() if k != "point")
    points = {s["id"]: s.get("point", 0) for s in state["list"]}
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, d in enumerate(sorted(glob.glob(os.path.join(ens, "samples", "*")))):
        with open(os.path.join(d, "series.csv"), newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["stage"] == "1"]
        label = labels.get(points.get(os.path.basename(d)), os.path.basename(d))
        ax.plot([float(r["eps2"]) for r in rows], [float(r["q"]) for r in rows],
                lw=0.9, color=f"C{i}", label=label)
    ax.set_xlabel(r"$\varepsilon_2$")
    ax.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv)
