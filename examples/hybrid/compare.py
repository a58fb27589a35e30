#!/usr/bin/env python3
"""Hybrid against dynamic SIC on two ensembles of the same samples (the same
seeds): state by state in the strictly quasistatic range of each dynamic run,
and the ensemble means of eps_2(q) and eps_v(q) against the sample-to-sample
scatter. docs/performance.md, "Hybrid SIC".

  compare.py DYNAMIC_DIR HYBRID_DIR LABEL OUT_PNG   (writes OUT_PNG and OUT_PNG.txt)

DYNAMIC_DIR, HYBRID_DIR: `grains ensemble` outputs (samples/NNN/states.csv).
"""
import csv
import math
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def states(path):
    with open(path) as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def seconds(sample_dir):
    """Wall time of the whole run (the preparation, the same for both methods, included)."""
    log = open(os.path.join(sample_dir, "log.txt")).read()
    total = re.findall(r"done in ([0-9.]+) s", log)
    return float(total[-1]) if total else math.nan



def samples(ens):
    d = os.path.join(ens, "samples")
    return sorted(os.path.join(d, s) for s in os.listdir(d) if os.path.exists(os.path.join(d, s, "states.csv")))


def mean_std(values):
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    m = sum(values) / n
    s = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1)) if n > 1 else math.nan
    return m, s


def main():
    dyn_dir, hyb_dir, label, out = sys.argv[1:5]
    dyn, hyb = samples(dyn_dir), samples(hyb_dir)
    names = [os.path.basename(s) for s in dyn if os.path.basename(s) in {os.path.basename(h) for h in hyb}]
    lines = [f"# {label}: hybrid against dynamic SIC, {len(names)} samples (seeds of the study + 0..{len(names) - 1})", ""]
    lines.append("## State by state, in the strictly quasistatic range of the dynamic run")
    lines.append("(its first states, as long as each is judged type I only; from q = 0.02, past the scatter")
    lines.append("that the criterion's tolerance leaves at the smallest strains)")
    lines.append("")
    lines.append("| sample | states (dynamic, hybrid) | q1 dynamic | states compared | median |d eps_2| / eps_2 | max | hybrid states reached statically | wall time of the run, preparation included: dynamic, hybrid (s) |")
    lines.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    per = {}
    for name in names:
        a = states(os.path.join(dyn_dir, "samples", name, "states.csv"))
        b = states(os.path.join(hyb_dir, "samples", name, "states.csv"))
        per[name] = (a, b)
        q1 = math.nan
        diffs = []
        for k in range(min(len(a), len(b))):
            if a[k]["rearranged"] != 0:
                break
            q1 = a[k]["q_target"]
            if a[k]["q_target"] < 0.02 - 1e-9:
                continue
            e = a[k]["eps2"]
            diffs.append(abs(b[k]["eps2"] - e) / abs(e))
        diffs.sort()
        med = diffs[len(diffs) // 2] if diffs else math.nan
        mx = diffs[-1] if diffs else math.nan
        static = sum(1 for r in b if r["method"] == 3)
        td, th = seconds(os.path.join(dyn_dir, "samples", name)), seconds(os.path.join(hyb_dir, "samples", name))
        lines.append(f"| {name} | {len(a)}, {len(b)} | {q1:.3f} | {len(diffs)} | {med:.2e} | {mx:.2e} | {static} of {len(b)} | {td:.0f}, {th:.0f} |")
    lines.append("")
    lines.append("## Ensemble means at given q (samples that reached it), against the sample-to-sample scatter")
    lines.append("")
    lines.append("| q | samples | eps_2 dynamic (mean ± r.m.s.) | eps_2 hybrid | difference / pooled r.m.s. | eps_v dynamic | eps_v hybrid | difference / pooled r.m.s. |")
    lines.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    qs = sorted({round(r["q_target"], 9) for a, b in per.values() for r in a})
    curve = {"q": [], "d2": [], "d2s": [], "h2": [], "h2s": [], "dv": [], "dvs": [], "hv": [], "hvs": []}
    worst = 0.0
    for q in qs:
        da, ha, dv, hv = [], [], [], []
        for a, b in per.values():
            ra = [r for r in a if abs(r["q_target"] - q) < 1e-9]
            rb = [r for r in b if abs(r["q_target"] - q) < 1e-9]
            if ra and rb:
                da.append(ra[0]["eps2"])
                ha.append(rb[0]["eps2"])
                dv.append(ra[0]["epsv"])
                hv.append(rb[0]["epsv"])
        if len(da) < 2:
            continue
        m2, s2 = mean_std(da)
        h2, t2 = mean_std(ha)
        mv, sv = mean_std(dv)
        h_v, t_v = mean_std(hv)
        for key, val in zip(curve, (q, m2, s2, h2, t2, mv, sv, h_v, t_v)):
            curve[key].append(val)
        # (against the pooled sample-to-sample r.m.s. of both methods)
        p2 = math.sqrt(0.5 * (s2 * s2 + t2 * t2))
        pv = math.sqrt(0.5 * (sv * sv + t_v * t_v))
        r2 = abs(h2 - m2) / p2 if p2 > 0 else math.nan
        rv = abs(h_v - mv) / pv if pv > 0 else math.nan
        if q >= 0.02:
            worst = max(worst, r2 if r2 == r2 else 0.0, rv if rv == rv else 0.0)
        n_q = len(qs)
        step = max(1, n_q // 12)
        if qs.index(q) % step == 0 or q == qs[-1]:
            lines.append(f"| {q:.3f} | {len(da)} | {m2:.4e} ± {s2:.1e} | {h2:.4e} ± {t2:.1e} | {r2:.2f} | {mv:.4e} ± {sv:.1e} | {h_v:.4e} ± {t_v:.1e} | {rv:.2f} |")
    lines.append("")
    lines.append(f"Largest |mean difference| / pooled r.m.s. over all q >= 0.02 with two or more samples: {worst:.2f}")
    last_d = mean_std([a[-1]["q_target"] for a, b in per.values()])
    last_h = mean_std([b[-1]["q_target"] for a, b in per.values()])
    lines.append(f"Last state reached (q): dynamic {last_d[0]:.3f} ± {last_d[1]:.3f}, hybrid {last_h[0]:.3f} ± {last_h[1]:.3f}")
    text = "\n".join(lines) + "\n"
    open(out + ".txt", "w").write(text)
    print(text)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (m, s, h, t, ylabel) in zip(axes, (("d2", "d2s", "h2", "h2s", r"$\varepsilon_2$"),
                                              ("dv", "dvs", "hv", "hvs", r"$\varepsilon_v$"))):
        q = curve["q"]
        for key, skey, name, color in ((m, s, "dynamic", "tab:blue"), (h, t, "hybrid", "tab:red")):
            y = curve[key]
            e = curve[skey]
            ax.plot(y, q, color=color, label=f"{name} (mean of {len(names)})")
            ax.fill_betweenx(q, [a - b for a, b in zip(y, e)], [a + b for a, b in zip(y, e)], color=color, alpha=0.2)
        ax.set_xlabel(ylabel)
        ax.set_ylabel("q")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(f"{label}: hybrid and dynamic SIC, mean ± r.m.s. over the samples")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
