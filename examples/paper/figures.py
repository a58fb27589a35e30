#!/usr/bin/env python3
"""The plots of examples/paper/ (SPEC §10) that are not the per-stage plots of
a run or the aggregate plots of an ensemble; scripts/figures.sh calls them.

usage:
  figures.py sweep ENSEMBLE_DIR OUT.png TITLE  q(eps_2) of the first stage of every
                                             sample of a sweep, one curve per point
  figures.py creep RUN_DIR OUT.png            eps_2 gained in each creep episode
                                             against the creep time (creep.csv)
  figures.py perturb RUN_DIR OUT.png          strains after each repeat of the
                                             perturbation stages (perturb.csv)

Debian's matplotlib: run it with /usr/bin/python3.
"""
import csv
import glob
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def sweep(ens, out, title):
    """q(eps_2), one curve per sweep point, labelled with its values."""
    with open(os.path.join(ens, "ensemble.json")) as f:
        state = json.load(f)
    labels = {}
    for pt in state.get("sweep", []):
        labels[pt["point"]] = ", ".join(f"{k.split('.')[-1]} = {v}" for k, v in pt.items() if k != "point")
    points = {s["id"]: s.get("point", 0) for s in state["list"]}
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, d in enumerate(sorted(glob.glob(os.path.join(ens, "samples", "*")))):
        rows = [r for r in read_rows(os.path.join(d, "series.csv")) if r["stage"] == "1"]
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


def creep(run, out):
    """eps_2 gained since the start of each creep episode, against t_creep."""
    rows = read_rows(os.path.join(run, "creep.csv"))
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
    fig.savefig(out, dpi=110)


def perturb(run, out):
    """Strains since the start of each perturbation stage, repeat by repeat."""
    rows = read_rows(os.path.join(run, "perturb.csv"))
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
    fig.savefig(out, dpi=110)


def main(argv):
    kinds = {"sweep": (sweep, 3), "creep": (creep, 2), "perturb": (perturb, 2)}
    if len(argv) < 2 or argv[1] not in kinds or len(argv) - 2 != kinds[argv[1]][1]:
        sys.exit(__doc__)
    kinds[argv[1]][0](*argv[2:])


if __name__ == "__main__":
    main(sys.argv)
