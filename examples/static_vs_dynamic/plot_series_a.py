#!/usr/bin/env python3
"""Static versus dynamic in the original's setting (series A): q(eps_2) of the
SIC staircase, the static method from the start, and the static restarts
from each state reached by a rearrangement (restarts.csv), with the state by
state comparison of eps_2 up to the static range's end.

usage: plot_series_a.py SIC_DIR STATIC_DIR OUT.png

SIC_DIR holds states.csv and restarts.csv of the SIC run (static_restarts),
STATIC_DIR states.csv and summary.json of the static run. Prints the
comparison (and writes it to OUT with the suffix .txt). Uses Debian's
matplotlib and numpy (run it with /usr/bin/python3).
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def rows(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if None not in r.values()]


def column(rs, name):
    return np.array([float(r[name]) for r in rs])


def comparison(sic, static, q1):
    """Static and SIC states at the same targets, up to q1: the largest
    relative difference in eps_2, and the q up to which it stays within 1%."""
    by_q = {round(float(r["q_target"]), 9): float(r["eps2"]) for r in sic}
    worst, lines = 0.0, []
    for r in static:
        q = round(float(r["q_target"]), 9)
        if q not in by_q or (q1 is not None and q > q1 + 1e-12):
            continue
        e_st, e_dy = float(r["eps2"]), by_q[q]
        rel = abs(e_st - e_dy) / abs(e_dy) if e_dy != 0 else 0.0
        worst = max(worst, rel)
        lines.append((q, e_st, e_dy, rel))
    # the longest run of consecutive states within 1%: (first q, last q)
    within, run = None, None
    for q, _, _, rel in lines:
        if rel <= 0.01:
            run = (run[0], q) if run else (q, q)
            if within is None or run[1] - run[0] > within[1] - within[0]:
                within = run
        else:
            run = None
    return worst, within, lines


def main(argv):
    if len(argv) != 4:
        sys.exit(__doc__)
    sic = rows(os.path.join(argv[1], "states.csv"))
    restarts = rows(os.path.join(argv[1], "restarts.csv"))
    static = rows(os.path.join(argv[2], "states.csv"))
    with open(os.path.join(argv[2], "summary.json")) as f:
        q1 = json.load(f).get("q1")
    worst, within, lines = comparison(sic, static, q1)
    e_sic, q_sic = column(sic, "eps2"), column(sic, "q")
    e_st, q_st = column(static, "eps2"), column(static, "q")
    rearr = np.array([r.get("rearranged") == "1" for r in sic], dtype=bool)

    fig, (ax, zoom, diff) = plt.subplots(1, 3, figsize=(15, 4.6))
    by_restart = {}
    for r in restarts:
        by_restart.setdefault(int(float(r["restart"])), []).append(r)
    for a in (ax, zoom):
        a.plot(np.r_[0.0, e_st], np.r_[0.0, q_st], "-", lw=3, color="tab:red", alpha=0.45,
               label="static method from the start")
        a.plot(np.r_[0.0, e_sic], np.r_[0.0, q_sic], "-", lw=1, color="tab:blue",
               label="SIC, dq = 1e-3 (dynamic, to equilibrium)")
        starts = sorted({int(float(r["from_state"])) - 1 for r in restarts})
        a.plot(e_sic[starts], q_sic[starts], "o", ms=3, mfc="none", color="tab:green",
               label="SIC states the static method restarts from")
        for k, rs in sorted(by_restart.items()):
            start = int(float(rs[0]["from_state"])) - 1
            e = np.r_[e_sic[start], column(rs, "eps2")]
            q = np.r_[q_sic[start], column(rs, "q")]
            a.plot(e, q, "-", lw=0.8, color="tab:green", alpha=0.8,
                   label="static restarts (stability intervals)" if k == min(by_restart) else None)
        if q1 is not None:
            a.axhline(q1, color="tab:red", ls=":", lw=1)
        a.set_xlabel(r"$\varepsilon_2$")
        a.set_ylabel(r"$q = \sigma_2/\sigma_1 - 1$")
        a.grid(alpha=0.3)
    ax.set_xscale("log")
    pos = e_sic[e_sic > 0]
    if len(pos):
        ax.set_xlim(0.5 * pos.min(), 2.0 * pos.max())
    ax.set_title("series A, 1024 disks: the SIC staircase")
    ax.legend(loc="upper left", fontsize=7)
    emax = 1.6 * max(e_st.max() if len(e_st) else 0.0, 1e-12)
    zoom.set_xlim(0.0, emax)
    zoom.set_ylim(0.0, 1.1 * max(q_sic.max() if len(q_sic) else 0.0, q1 or 0.0))
    zoom.set_title("small strains" + ("" if q1 is None else f": static range to q1 = {q1:g}"))
    if lines:
        qs = np.array([l[0] for l in lines])
        diff.semilogy(qs, [max(l[3], 1e-6) for l in lines], ".", ms=3, color="tab:purple")
        diff.axhline(0.01, color="k", ls=":", lw=1)
    diff.set_xlabel("q")
    diff.set_ylabel(r"$|\varepsilon_2^{static} - \varepsilon_2^{SIC}| / \varepsilon_2^{SIC}$")
    diff.set_title("state by state, same target q")
    diff.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(argv[3], dpi=110)

    text = [f"static q1 = {q1}",
            f"states compared (same target q, up to q1): {len(lines)}",
            f"largest relative difference of eps_2: {worst:.4f}"
            + (f" (at q = {max(lines, key=lambda l: l[3])[0]:g})" if lines else ""),
            f"largest absolute difference of eps_2: "
            f"{max((abs(l[1] - l[2]) for l in lines), default=0.0):.3e}",
            "every state within 1%: " + ("none" if within is None else
                                         f"from q = {within[0]:g} to q = {within[1]:g}"),
            f"SIC states: {len(sic)}, reached by a rearrangement: {int(rearr.sum())}, "
            f"static restarts: {len(by_restart)}"]
    for q in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6):
        near = [l for l in lines if abs(l[0] - q) < 1e-9]
        if near:
            text.append(f"q = {q}: eps_2 static {near[0][1]:.4e}, SIC {near[0][2]:.4e}, "
                        f"difference {100 * near[0][3]:.2f}%")
    # Each restart against the SIC from its state to the next restart's state
    # (the next jump): the ratio of their eps_2 since the restart's state, at
    # the last SIC state before the next jump; restarts with >= 5 such states.
    starts = sorted({int(float(r["from_state"])) for r in restarts})
    ratios = []
    for k, rs in sorted(by_restart.items()):
        f = int(float(rs[0]["from_state"]))
        nxt = min([x for x in starts if x > f], default=len(sic) + 1)
        m = min(len(rs), len(sic) - f, nxt - f - 1)
        if m >= 5:
            de_st = float(rs[m - 1]["eps2"]) - e_sic[f - 1]
            de_dy = e_sic[f + m - 1] - e_sic[f - 1]
            if de_dy != 0.0:
                ratios.append((f, q_sic[f - 1], m, de_st / de_dy))
    if ratios:
        rs_ = sorted(r[3] for r in ratios)
        text.append(f"restarts followed by >= 5 SIC states before the next jump: {len(ratios)}; "
                    f"their eps_2 up to it over the SIC's: median {rs_[len(rs_) // 2]:.2f}, "
                    f"range {rs_[0]:.2f}-{rs_[-1]:.2f}")
        for f, qf, m, r in ratios:
            text.append(f"  restart from SIC state {f} (q = {qf:.3f}), {m} states: {r:.2f}")
    with open(os.path.splitext(argv[3])[0] + ".txt", "w") as f:
        f.write("\n".join(text) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main(sys.argv)
