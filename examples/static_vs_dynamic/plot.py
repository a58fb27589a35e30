#!/usr/bin/env python3
"""Static versus dynamic: q(eps_2) of a SIC staircase and of the static method
from the same prepared sample, with the small-strain range blown up.

usage: plot.py SIC_STATES.csv STATIC_STATES.csv STATIC_SUMMARY.json OUT.png

Uses Debian's matplotlib and numpy (run it with /usr/bin/python3).
"""
import csv
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def states(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    q = np.array([float(r["q"]) for r in rows])
    eps2 = np.array([float(r["eps2"]) for r in rows])
    # Start both curves at the isotropic state (q = 0, eps_2 = 0).
    return np.concatenate([[0.0], eps2]), np.concatenate([[0.0], q])


def main(argv):
    if len(argv) != 5:
        sys.exit(__doc__)
    e_sic, q_sic = states(argv[1])
    e_st, q_st = states(argv[2])
    with open(argv[3]) as f:
        summary = json.load(f)
    q1 = summary.get("q1")
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(10, 4.2))
    for a in (ax, zoom):
        a.plot(e_sic, q_sic, "o-", ms=3, lw=1, color="tab:blue", label="SIC (dynamic, to equilibrium)")
        a.plot(e_st, q_st, "s-", ms=3, lw=1, color="tab:red", label="static method")
        if q1 is not None:
            a.axhline(q1, color="tab:red", ls=":", lw=1)
        a.set_xlabel(r"$\varepsilon_2$")
        a.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
        a.grid(alpha=0.3)
    ax.set_title("whole SIC staircase")
    ax.legend(loc="lower right", fontsize=8)
    # The range where the static method holds, blown up.
    emax = 1.3 * max(e_st.max(), 1e-12)
    zoom.set_xlim(0.0, emax)
    top = q_st.max() if q1 is None else max(q1, q_st.max())
    zoom.set_ylim(0.0, 1.15 * top)
    zoom.set_title("small strains: the static method's range" + ("" if q1 is None else f" (q1 = {q1:g})"))
    fig.tight_layout()
    fig.savefig(argv[4], dpi=110)


if __name__ == "__main__":
    main(sys.argv)
