#!/usr/bin/python3
"""Plot each biaxial stage of a `grains run` as one PNG.

For every biaxial stage k (kind "src", "sic" or "static", or any stage whose
kind is unknown) this writes DIR/stage<k>_<kind>.png: a top panel of the
deviator ratio q = (sigma2 - sigma1)/sigma1 against eps_2 and a bottom panel of
the volumetric strain eps_v against eps_2 (soil-mechanics signs, compression
positive, plotted as recorded). The series is drawn as a line and the
equilibrium states as markers. For every shear stage (kind "shear") it
writes DIR/stage<k>_shear.png from shear.csv: the effective friction
mu_eff = -sigma12/sigma2 (top) and the solid fraction phi (bottom) against
the shear strain gamma, with the mean inertial number in the title.

Inputs, all in the run directory DIR:
  series.csv    time series, columns include stage, eps2, epsv, q (required;
                series.csv.partial is read when series.csv is missing)
  states.csv    equilibrium states, same columns (optional; or .partial)
  shear.csv     rows of the shear stages: stage, gamma, mu_eff, phi,
                inertial (needed for a shear stage; or .partial)
  summary.json  optional; "stages": [{"index": k, "kind": ...}], "n", "kappa"

Usage: plot_stage.py DIR [--dpi N] [--stage K]
Exit status: 0 on success (also when nothing is plotted), 2 when DIR or its
series is missing, 1 when an input cannot be used.
"""
import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

BIAXIAL = {"src", "sic", "static"}
NEEDED = ("stage", "eps2", "epsv", "q")


class InputError(Exception):
    """An input file exists but cannot be used."""


def find_csv(run_dir, name):
    """Return the path of DIR/name, else of DIR/name.partial, else None."""
    for candidate in (name, name + ".partial"):
        path = os.path.join(run_dir, candidate)
        if os.path.isfile(path):
            return path
    return None


def read_csv(path):
    """Read a numeric CSV into {column: float array}.

    A header-only file gives empty arrays. Rows with the wrong number of
    fields (e.g. the half-written last line of a .partial file) are dropped;
    fields that are not numbers read as nan.
    """
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise InputError(f"{path}: empty file, no header")
    header = [name.strip() for name in rows[0]]
    missing = [c for c in NEEDED if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}")

    def number(text):
        try:
            return float(text)
        except ValueError:
            return math.nan

    data = [[number(v) for v in r] for r in rows[1:] if len(r) == len(header)]
    table = np.array(data, dtype=float).reshape(len(data), len(header))
    return {name: table[:, i] for i, name in enumerate(header)}


def read_summary(run_dir):
    """Return (kinds {stage: kind} or None when unknown, title suffix)."""
    try:
        with open(os.path.join(run_dir, "summary.json")) as f:
            summary = json.load(f)
    except (OSError, ValueError):
        return None, ""
    if not isinstance(summary, dict):
        return None, ""
    kinds = None
    stages = summary.get("stages")
    if isinstance(stages, list):
        kinds = {int(s["index"]): str(s["kind"]) for s in stages
                 if isinstance(s, dict) and "index" in s and "kind" in s}
    extra = [f"{label} = {summary[key]:g}" for key, label in (("n", "n"), ("kappa", "κ"))
             if isinstance(summary.get(key), (int, float))
             and not isinstance(summary.get(key), bool)]
    return kinds, ", ".join(extra)


def stage_numbers(*tables):
    """Return the sorted set of integer stage indices present in the tables."""
    found = set()
    for table in tables:
        if table is not None:
            found.update(int(s) for s in table["stage"] if np.isfinite(s))
    return found


def select(table, stage):
    """Return (eps2, q, epsv) arrays of the rows of one stage (empty if none)."""
    if table is None:
        return np.empty(0), np.empty(0), np.empty(0)
    rows = table["stage"] == stage
    return table["eps2"][rows], table["q"][rows], table["epsv"][rows]


def finite(x, y):
    """Return x, y restricted to the points where both are finite."""
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def select_types(table, stage):
    """Return (eps2_I, eps2_II, epsv_I, epsv_II, q) of one stage's states, or None.

    The cumulative type I (the network's own response) and type II
    (rearrangements) strains of SIC and static states (docs/model.md §8);
    None where the table has no such columns or no finite value.
    """
    names = ("eps2_I", "eps2_II", "epsv_I", "epsv_II")
    if table is None or any(n not in table for n in names):
        return None
    rows = table["stage"] == stage
    cols = [table[n][rows] for n in names] + [table["q"][rows]]
    if not np.isfinite(cols[0]).any():
        return None
    return cols


def save_png(fig, path, dpi):
    """Write fig to path as PNG atomically (a temporary file renamed), and close it."""
    tmp = os.path.join(os.path.dirname(path),
                       f"{os.path.basename(path)[:-4]}.tmp-{os.getpid()}.png")
    try:
        fig.savefig(tmp, dpi=dpi, format="png", metadata={"Software": None})
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)


def plot_stage(path, stage, kind, series, states, suffix, dpi):
    """Draw one stage into path (atomically); return False if nothing to draw."""
    s_eps2, s_q, s_epsv = select(series, stage)
    e_eps2, e_q, e_epsv = select(states, stage)
    curves = [finite(s_eps2, s_q), finite(s_eps2, s_epsv),
              finite(e_eps2, e_q), finite(e_eps2, e_epsv)]
    if not any(x.size for x, _ in curves):
        return False

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 6.4))
    for ax, line, marks, ylabel in ((top, curves[0], curves[2], "q = (σ₂ − σ₁)/σ₁"),
                                    (bottom, curves[1], curves[3], "ε_v")):
        ax.plot(*line, "-", color="C0", lw=1.2, label="series")
        if marks[0].size:
            ax.plot(*marks, "o", color="C3", ms=4, label="equilibrium states")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    types = select_types(states, stage)
    if types is not None:
        e2i, e2ii, evi, evii, tq = types
        top.plot(*finite(e2i, tq), "--", color="C2", lw=1.0, label="type I (network)")
        top.plot(*finite(e2ii, tq), ":", color="C1", lw=1.4, label="type II (rearrangements)")
        bottom.plot(*finite(e2i, evi), "--", color="C2", lw=1.0)
        bottom.plot(*finite(e2ii, evii), ":", color="C1", lw=1.4)
    if curves[2][0].size:
        top.legend(loc="best", fontsize="small")
    bottom.set_xlabel("ε₂")
    title = f"stage {stage}: {kind}"
    top.set_title(f"{title}, {suffix}" if suffix else title)
    fig.tight_layout()

    save_png(fig, path, dpi)
    return True


def plot_shear(path, stage, shear, suffix, dpi):
    """Draw shear stage `stage` of shear.csv into path; False if nothing to draw."""
    if shear is None or any(c not in shear for c in ("stage", "gamma", "mu_eff", "phi", "inertial")):
        return False
    keep = shear["stage"] == stage
    gamma, mu, phi, inertial = (shear[c][keep] for c in ("gamma", "mu_eff", "phi", "inertial"))
    if not finite(gamma, mu)[0].size:
        return False
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 6.4))
    top.plot(*finite(gamma, mu), "-", color="C0", lw=1.0)
    top.set_ylabel("μ_eff = −σ₁₂/σ₂₂")
    top.axhline(0.0, color="0.6", lw=0.6)
    bottom.plot(*finite(gamma, phi), "-", color="C2", lw=1.0)
    bottom.set_ylabel("Φ")
    bottom.set_xlabel("γ (shear strain)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    i = inertial[np.isfinite(inertial)]
    title = f"stage {stage}: shear, I ≈ {np.mean(i):.2g}" if i.size else f"stage {stage}: shear"
    top.set_title(f"{title}, {suffix}" if suffix else title)
    fig.tight_layout()
    save_png(fig, path, dpi)
    return True


def main(argv=None):
    """Parse the command line, plot the stages, return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir", help="run directory written by `grains run`")
    parser.add_argument("--dpi", type=int, default=150, help="resolution (default 150)")
    parser.add_argument("--stage", type=int, help="plot only this stage")
    args = parser.parse_args(argv)
    if args.dpi <= 0:
        parser.error("--dpi must be positive")

    if not os.path.isdir(args.dir):
        print(f"plot_stage: no such directory: {args.dir}", file=sys.stderr)
        return 2
    series_path = find_csv(args.dir, "series.csv")
    if series_path is None:
        print(f"plot_stage: neither {os.path.join(args.dir, 'series.csv')} "
              "nor series.csv.partial exists", file=sys.stderr)
        return 2
    states_path = find_csv(args.dir, "states.csv")
    shear_path = find_csv(args.dir, "shear.csv")
    try:
        series = read_csv(series_path)
        states = read_csv(states_path) if states_path else None
        shear = read_csv(shear_path) if shear_path else None
    except (OSError, InputError) as err:
        print(f"plot_stage: {err}", file=sys.stderr)
        return 1
    kinds, suffix = read_summary(args.dir)

    # Fixed style and bundled font: the output must not depend on a user
    # matplotlibrc or on which system fonts the font cache found.
    matplotlib.rcdefaults()
    plt.rcParams.update({"font.family": "DejaVu Sans", "svg.hashsalt": "grains"})

    stages = stage_numbers(series, states) | set(kinds or {})
    if args.stage is not None:
        stages &= {args.stage}
    written = 0
    for stage in sorted(stages):
        kind = (kinds or {}).get(stage, "stage")
        if kind == "shear":
            path = os.path.join(args.dir, f"stage{stage}_shear.png")
            if plot_shear(path, stage, shear, suffix, args.dpi):
                print(path)
                written += 1
            else:
                print(f"plot_stage: shear stage {stage} has no rows in shear.csv, skipped",
                      file=sys.stderr)
            continue
        if kind != "stage" and kind not in BIAXIAL:
            continue
        path = os.path.join(args.dir, f"stage{stage}_{kind}.png")
        if plot_stage(path, stage, kind, series, states, suffix, args.dpi):
            print(path)
            written += 1
        else:
            print(f"plot_stage: stage {stage} ({kind}) has no finite points, skipped",
                  file=sys.stderr)
    if not written:
        what = f"stage {args.stage}" if args.stage is not None else "any stage"
        print(f"plot_stage: nothing plotted for {what} in {args.dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
