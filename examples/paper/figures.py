#!/usr/bin/env python3
"""The plots of examples/paper/ (docs/model.md §10) that are not the per-stage plots of
a run or the aggregate plots of an ensemble; scripts/figures.sh calls them.

usage:
  figures.py sweep ENSEMBLE_DIR OUT.png TITLE  q(eps_2) of the first stage of every
                                             sample of a sweep, one curve per point
  figures.py rate ENSEMBLE_DIR SIC_RUN_DIR OUT.png
                                             q and eps_v against eps_2 of the SRC
                                             sweep points, with the SIC states
  figures.py creep RUN_DIR OUT.png            eps_2 gained in each creep episode
                                             against the creep time (creep.csv),
                                             the one that flowed marked
  figures.py perturb RUN_DIR OUT.png          strains after each repeat of the
                                             perturbation stages (perturb.csv),
                                             the repeats judged a rearrangement
                                             marked
  figures.py q1 OUT.png TITLE ENSEMBLE_DIR...  q1 (summary.json) of every sample
                                             against N, with the mean and r.m.s.
                                             spread per N; the table is printed

Debian's matplotlib: run it with /usr/bin/python3.
"""
import csv
import glob
import json
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def sweep_samples(ens):
    """(label, point, first-stage rows of series.csv) of every sample of an
    ensemble, in id order; the label gives the sweep point's values, point is
    the dict {key: value} of the point."""
    with open(os.path.join(ens, "ensemble.json")) as f:
        state = json.load(f)
    sweep = {pt["point"]: {k: v for k, v in pt.items() if k != "point"} for pt in state.get("sweep", [])}
    points = {s["id"]: s.get("point", 0) for s in state["list"]}
    for d in sorted(glob.glob(os.path.join(ens, "samples", "*"))):
        rows = [r for r in read_rows(os.path.join(d, "series.csv")) if r["stage"] == "1"]
        point = sweep.get(points.get(os.path.basename(d)), {})
        label = ", ".join(f"{k.split('.')[-1]} = {v}" for k, v in point.items()) or os.path.basename(d)
        yield label, point, rows


def sweep(ens, out, title):
    """q(eps_2), one curve per sweep point, labelled with its values."""
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, (label, _, rows) in enumerate(sweep_samples(ens)):
        ax.plot([float(r["eps2"]) for r in rows], [float(r["q"]) for r in rows],
                lw=0.9, color=f"C{i}", label=label)
    ax.set_xlabel(r"$\varepsilon_2$")
    ax.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def rate(ens, sic, out):
    """q and eps_v against eps_2 for each SRC point (gamma, zeta) and the SIC
    states of the same sample (docs/model.md §10: gamma -> 0)."""
    fig, (aq, av) = plt.subplots(1, 2, figsize=(11, 4.2))
    gammas = []
    for label, point, rows in sweep_samples(ens):
        e2 = [float(r["eps2"]) for r in rows]
        ls = "--" if float(point.get("contact.zeta", 1.0)) == 0.0 else "-"
        gamma = point.get("stage.1.gamma")
        gammas += [] if gamma in gammas else [gamma]
        color = f"C{gammas.index(gamma)}"
        aq.plot(e2, [float(r["q"]) for r in rows], ls, lw=0.9, color=color, label=label)
        av.plot(e2, [float(r["epsv"]) for r in rows], ls, lw=0.9, color=color, label=label)
    states = [r for r in read_rows(os.path.join(sic, "states.csv")) if r["stage"] == "1"]
    targets = [float(r["q_target"]) for r in states]
    dq = targets[1] - targets[0] if len(targets) > 1 else float("nan")
    with open(os.path.join(sic, "summary.json")) as f:
        n = json.load(f)["n"]
    e2 = [0.0] + [float(r["eps2"]) for r in states]
    aq.plot(e2, [0.0] + [float(r["q"]) for r in states], "o-", ms=2.5, lw=0.5, color="k",
            label=f"SIC, dq = {dq:.3g} (gamma -> 0)")
    av.plot(e2, [0.0] + [float(r["epsv"]) for r in states], "o-", ms=2.5, lw=0.5, color="k", label="SIC")
    aq.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
    av.set_ylabel(r"$\varepsilon_v$ (> 0: contraction)")
    for ax in (aq, av):
        ax.set_xlabel(r"$\varepsilon_2$")
        ax.grid(alpha=0.3)
    aq.legend(fontsize=8)
    fig.suptitle(f"one sample of {n} disks, mu = 0.5, kappa = 1e4: SRC at two gamma and zeta, and SIC")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def creep(run, out):
    """eps_2 gained since the start of each creep episode, against t_creep, on
    a log scale; an episode that flowed (summary.json, ended_early) is marked."""
    rows = read_rows(os.path.join(run, "creep.csv"))
    with open(os.path.join(run, "summary.json")) as f:
        ended = json.load(f).get("ended_early", "")
    flow = re.match(r"stage (\d+) \(\w+\): creep episode (\d+) flows", ended)
    flowed = (int(flow.group(1)), int(flow.group(2))) if flow else None
    episodes = sorted({(int(r["stage"]), int(r["episode"])) for r in rows})
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for i, key in enumerate(episodes):
        rs = [r for r in rows if (int(r["stage"]), int(r["episode"])) == key]
        e0 = float(rs[0]["eps2"])
        pts = [(float(r["t_creep"]), float(r["eps2"]) - e0) for r in rs[1:]]
        pts = [(t, d) for t, d in pts if d > 0.0]
        regime = "flows" if key == flowed else "stops"
        ax.plot([t for t, _ in pts], [d for _, d in pts], color=f"C{i}", lw=1.2,
                ls="--" if key == flowed else "-",
                label=f"eps2 = {e0:.4f}, q = {float(rs[0]['q']):.2f}: {regime}")
    ax.set_yscale("log")
    ax.set_xlabel(r"creep time $t/\tau$")
    ax.set_ylabel(r"$\varepsilon_2$ gained in the episode")
    ax.set_title("creep: the axial stress held (episodes of one SRC test)")
    ax.grid(alpha=0.3, which="both")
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
        moved = [i + 1 for i, r in enumerate(rs) if r.get("rearranged") == "1"]
        for key, label, color in (("eps2_stage", r"$\varepsilon_2$", "C0"),
                                  ("eps1_stage", r"$\varepsilon_1$", "C1"),
                                  ("epsv_stage", r"$\varepsilon_v$", "C2")):
            ys = [0.0] + [float(r[key]) for r in rs]
            ax.plot(rep, ys, "o-", ms=3, color=color, label=label)
            ax.plot([rep[i] for i in moved], [ys[i] for i in moved], "o", ms=7, mfc="none",
                    color="k", label="a rearrangement (model.md §8)" if key == "eps2_stage" and moved else None)
        ax.set_title(f"stage {stage}: q = {float(rs[0]['q']):.2f}")
        ax.set_xlabel("repeat (a fresh random force set, to equilibrium)")
        ax.set_ylabel("strain since the stage start")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def q1(out, title, *ensembles):
    """q1 of every sample (the end of the static method's stability range)
    against N, the mean and r.m.s. spread per N."""
    by_n = {}
    for ens in ensembles:
        for d in sorted(glob.glob(os.path.join(ens, "samples", "*"))):
            path = os.path.join(d, "summary.json")
            if not os.path.exists(path):
                continue
            with open(path) as f:
                summ = json.load(f)
            if summ.get("q1") is not None:
                by_n.setdefault(int(summ["n"]), []).append(float(summ["q1"]))
    fig, ax = plt.subplots(figsize=(6, 4.2))
    print("| N | samples | q1 of each | mean | r.m.s. spread |")
    print("| --- | --- | --- | --- | --- |")
    for n, qs in sorted(by_n.items()):
        mean = sum(qs) / len(qs)
        sd = (sum((q - mean) ** 2 for q in qs) / (len(qs) - 1)) ** 0.5 if len(qs) > 1 else 0.0
        ax.plot([n] * len(qs), qs, "o", ms=4, mfc="none", color="C0")
        ax.errorbar([n], [mean], yerr=[sd], fmt="s", color="C3", capsize=4)
        print(f"| {n} | {len(qs)} | {', '.join(f'{q:.2f}' for q in qs)} | {mean:.3f} | {sd:.3f} |")
    ax.set_xscale("log")
    ax.set_xlabel("N (disks)")
    ax.set_ylabel("q1, end of the static range")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv):
    kinds = {"sweep": (sweep, 3), "rate": (rate, 3), "creep": (creep, 2), "perturb": (perturb, 2)}
    if len(argv) >= 5 and argv[1] == "q1":
        q1(*argv[2:])
        return
    if len(argv) < 2 or argv[1] not in kinds or len(argv) - 2 != kinds[argv[1]][1]:
        sys.exit(__doc__)
    kinds[argv[1]][0](*argv[2:])


if __name__ == "__main__":
    main(sys.argv)
