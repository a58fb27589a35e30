#!/usr/bin/env python3
"""SPEC §10, the last figure: repeated random-load perturbations at a low and
a high q (examples/perturb.toml: stages 2 and 4), the strains since the start
of each perturbation stage after each repeat.

usage: plot_perturb.py RUN_DIR OUT.png    (Debian's matplotlib: /usr/bin/python3)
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
    with open(os.path.join(argv[1], "perturb.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    stages = sorted({int(r["stage"]) for r in rows})
    fig, axes = plt.subplots(1, len(stages), figsize=(5 * len(stages), 4), squeeze=False)
    for ax, stage in zip(axes[0], stages):
        rs = [r for r in rows if int(r["stage"]) == stage]
        rep = [0] + [int(r["repeat"]) for r in rs]
        for key, label, color in (("eps2_stage", r"$\varepsilon_2$", "C0"),
                                  ("eps1_stage", r"$\varepsilon_1$", "C1"),
                                  ("epsv_stage", r"$\varepsilon_v$", "C2")):
            ax.plot(rep, [0.0] + [float(r[key]) for r in rs], "o-", ms=3, color=color, label=label)
        ax.set_title(f"stage {stage}: q = {float(rs[0]['q']):.2f}")
        ax.set_xlabel("repeat (a fresh random force set, to equilibrium)")
        ax.set_ylabel("strain since the stage start")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(argv[2], dpi=110)


if __name__ == "__main__":
    main(sys.argv)
