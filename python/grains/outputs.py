"""A run directory (docs/file-formats.md) as numpy arrays and dicts."""
import csv
import json
import math
import os

import numpy as np

TABLES = ("preparation", "series", "states", "creep", "perturb", "shear", "restarts")


def read_table(path):
    """A CSV table of grains as {column: numpy array}: numbers as float64
    (nan where empty), integer columns (stage, step, counts) as int64, text
    columns as str."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty table (no header)")
    header, body = rows[0], rows[1:]
    out = {}
    for c, name in enumerate(header):
        col = [r[c] if c < len(r) else "" for r in body]
        try:
            values = [float(v) if v != "" else math.nan for v in col]
        except ValueError:
            out[name] = np.array(col, dtype=str)
            continue
        if all(v != "" and "." not in v and "e" not in v.lower() and "n" not in v.lower() for v in col) and col:
            out[name] = np.array([int(v) for v in col], dtype=np.int64)
        else:
            out[name] = np.array(values, dtype=np.float64)
    return out


class Run:
    """The outputs of a run directory: .study (grains.Study), .summary (dict),
    .tables (names present), .series, .states, ... ({column: array}; None
    where the run wrote no such table), .snapshots (sample files, sorted),
    .pictures (PNG files)."""

    def __init__(self, path):
        from ._core import Study

        self.path = os.fspath(path)
        if not os.path.isfile(os.path.join(self.path, "study.toml")):
            raise FileNotFoundError(f"{self.path}: not a grains run directory (no study.toml)")
        self.study = Study.from_file(os.path.join(self.path, "study.toml"))
        summary = os.path.join(self.path, "summary.json")
        self.summary = json.load(open(summary)) if os.path.isfile(summary) else None
        self.tables = []
        for name in TABLES:
            p = os.path.join(self.path, f"{name}.csv")
            table = read_table(p) if os.path.isfile(p) else None
            setattr(self, name, table)
            if table is not None:
                self.tables.append(name)
        snaps = os.path.join(self.path, "snapshots")
        self.snapshots = sorted(os.path.join(snaps, f) for f in os.listdir(snaps) if f.endswith(".h5")) \
            if os.path.isdir(snaps) else []
        self.pictures = sorted(os.path.join(r, f) for r, _, fs in os.walk(self.path) for f in fs if f.endswith(".png"))

    @property
    def complete(self):
        """True once the run has ended (summary.json written, no checkpoint left)."""
        return self.summary is not None and not os.path.exists(os.path.join(self.path, "checkpoint.h5"))

    def stage(self, k, table="series"):
        """The rows of stage k (1, 2, ...) of a table."""
        t = getattr(self, table)
        if t is None:
            raise ValueError(f"{self.path}: no {table}.csv")
        keep = t["stage"] == k
        return {c: v[keep] for c, v in t.items()}

    def __repr__(self):
        return f"<grains.Run {self.path}: {', '.join(self.tables)}>"


def read_run(path):
    """The outputs of a run directory (grains run, grains.run)."""
    return Run(path)
