#!/usr/bin/python3
"""The snapshots' ParaView files read by VTK itself (python3-vtk9), an
independent reader of the format: a short `grains run` writes them binary
(the default) and ascii (`--set output.vtp=ascii`); VTK's XML PolyData reader
must give the same arrays, bit for bit, and the same cells from both, and
the grains' points and radii must be the snapshot .h5's.

Run: GRAINS_BIN=build/bin/grains /usr/bin/python3 tests/python/test_vtp_vtk.py
Exits 77 (skipped) where the vtk module is not installed (apt install
python3-vtk9; not a dependency of the build), nonzero at the first failure.
"""
import glob
import os
import subprocess
import sys
import tempfile

import h5py
import numpy as np

try:
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy
except ImportError:
    print("SKIP: no vtk module (python3-vtk9)")
    sys.exit(77)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GRAINS = os.environ.get("GRAINS_BIN", os.path.join(REPO, "build", "bin", "grains"))

STUDY = """
[sample]
n = 250
seed = 4
[contact]
kappa = 1e4
mu = 0.5
[preparation]
mu = 0.15
[[stage]]
kind = "src"
gamma = 1e-3
eps2_max = 0.004
snapshot_at = [0.002]
"""


def check(condition, message):
    if not condition:
        print(f"FAIL: {message}", file=sys.stderr)
        sys.exit(1)


def read(path):
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(path)
    reader.Update()
    check(reader.GetErrorCode() == 0, f"{path}: VTK reader error {reader.GetErrorCode()}")
    return reader.GetOutput()


def arrays(pd):
    out = {}
    for data in (pd.GetPointData(), pd.GetCellData(), pd.GetFieldData()):
        for k in range(data.GetNumberOfArrays()):
            a = data.GetAbstractArray(k)
            out[a.GetName()] = vtk_to_numpy(a)
    out["(points)"] = vtk_to_numpy(pd.GetPoints().GetData())
    for name, cells in (("(verts)", pd.GetVerts()), ("(lines)", pd.GetLines())):
        out[name + " connectivity"] = vtk_to_numpy(cells.GetConnectivityArray())
        out[name + " offsets"] = vtk_to_numpy(cells.GetOffsetsArray())
    return out


def main():
    with tempfile.TemporaryDirectory() as tmp:
        study = os.path.join(tmp, "study.toml")
        with open(study, "w") as f:
            f.write(STUDY)
        runs = {}
        for encoding in ("binary", "ascii"):
            out = os.path.join(tmp, encoding)
            args = [GRAINS, "run", study, "--out", out, "-q", "--no-pictures"]
            if encoding == "ascii":
                args += ["--set", "output.vtp=ascii"]
            subprocess.run(args, check=True)
            runs[encoding] = out
        stems = sorted(os.path.basename(p)[: -len("_grains.vtp")]
                       for p in glob.glob(os.path.join(runs["binary"], "snapshots", "*_grains.vtp")))
        check(len(stems) == 2, f"two snapshots expected, found {stems}")
        for stem in stems:
            for kind in ("grains", "contacts"):
                paths = {e: os.path.join(runs[e], "snapshots", f"{stem}_{kind}.vtp") for e in runs}
                with open(paths["binary"], "rb") as f:
                    check(b'<AppendedData encoding="raw">' in f.read(), f"{paths['binary']}: not binary")
                sizes = {e: os.path.getsize(p) for e, p in paths.items()}
                check(sizes["binary"] < sizes["ascii"], f"{stem}_{kind}: binary {sizes}")
                a, b = (arrays(read(paths[e])) for e in ("ascii", "binary"))
                check(a.keys() == b.keys(), f"{stem}_{kind}: arrays {sorted(a)} vs {sorted(b)}")
                for name in a:
                    x, y = a[name], b[name]
                    check(x.dtype == y.dtype and x.shape == y.shape,
                          f"{stem}_{kind} {name}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
                    check(np.array_equal(x.view(np.uint8), y.view(np.uint8)), f"{stem}_{kind} {name}: bits differ")
                n = len(b["(points)"])
                check(n > 100, f"{stem}_{kind}: {n} points")
                if kind == "grains":
                    with h5py.File(os.path.join(runs["binary"], "snapshots", stem + ".h5"), "r") as h:
                        check(np.array_equal(b["(points)"][:, :2], h["position"][()]), f"{stem}: points vs .h5")
                        check(np.array_equal(b["radius"], h["radius"][()]), f"{stem}: radius vs .h5")
                        check(np.all(b["(points)"][:, 2] == 0.0), f"{stem}: z")
                print(f"{stem}_{kind}: {len(a)} arrays bit-equal (ascii {sizes['ascii']} B, binary {sizes['binary']} B)")
    print("ok")


if __name__ == "__main__":
    main()
