#!/usr/bin/env python3
"""SPEC §10, the creep figure: in each creep episode of a run (creep.csv),
the axial strain gained since the episode started against the creep time,
with the q it is held at.

usage: plot_creep.py RUN_DIR OUT.png    (Debian's matplotlib: /usr/bin/python3)
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    with open(os.path.join(argv[1], "creep.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    episodes = sorted({(int(r["stage"]), int(r["episode"])) for r in rows})
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, key in enumerate(episodes):
        rs = [r for r in rows if (int(r["stage"]), int(r["episode"])) == key]
        e0 = float(rs[0]["eps2"])
        ax.plot([float(r["t_creep"]) for r in rs], [float(r["eps2"]) - e0 for r in rs],
                color=f"C{i}", lw=1.2,
                label=f"stage {key[0]}, episode {key[1]}: eps2 = {e0:.4f}, q = {float(rs[0]['q']):.2f}")
    ax.set_xlabel(r"creep time $t/\tau$")
    ax.set_ylabel(r"$\varepsilon_2$ gained in the episode")
    ax.set_title("creep: the axial stress held, to equilibrium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(argv[2], dpi=110)


if __name__ == "__main__":
    main(sys.argv)
