#!/usr/bin/python3
"""Self-checking test of python/plot_stage.py (plain script, no pytest).

Run: /usr/bin/python3 tests/python/test_plot_stage.py
Builds synthetic run directories, runs the plotter as a subprocess and checks
its files, output and exit codes. Exits nonzero at the first failure.
"""
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(REPO, "python", "plot_stage.py")
PYTHON = "/usr/bin/python3"
COLUMNS = ["step", "stage", "t", "eps1", "eps2", "epsv", "q", "p",
           "sigma1", "sigma2", "z", "phi"]


def check(condition, message):
    """Stop the test with a clear message when condition is false."""
    if not condition:
        print(f"FAIL: {message}", file=sys.stderr)
        sys.exit(1)


def row(stage, i, q, eps2=None, extra=""):
    """One CSV row of stage with strain index i and deviator ratio q."""
    eps2 = 1e-4 * i if eps2 is None else eps2
    epsv = 0.7 * eps2 - 1e-5 * i * i / 50
    values = [i, stage, 0.5 * i, -0.3 * eps2, eps2, epsv, q, (2 + q) / 2,
              1.0, 1.0 + q, 4.0, 0.84]
    return ",".join(repr(float(v)) for v in values) + extra


def write_run(run_dir, partial=False, summary=True):
    """Write a synthetic run: 1 src (50 rows), 2 creep, 3 sic with states."""
    os.makedirs(run_dir, exist_ok=True)
    series = [",".join(COLUMNS)]
    series += [row(1, i, 0.5 * i / 49) for i in range(50)]
    series += [row(2, 50 + i, 0.5) for i in range(10)]
    series += [row(3, 60 + i, 0.5 + 0.01 * i) for i in range(20)]
    series.append(row(3, 80, float("nan"), eps2=float("inf")))  # not finite: dropped
    states = [",".join(COLUMNS + ["steps_to_equilibrium"])]
    states += [row(3, 60 + 4 * i, 0.5 + 0.04 * i, extra=",1200") for i in range(5)]
    suffix = ".partial" if partial else ""
    # A run in progress may leave a half-written last line: it must be ignored.
    tail = row(3, 81, 9.0)[:12] if partial else ""
    with open(os.path.join(run_dir, "series.csv" + suffix), "w") as f:
        f.write("\n".join(series) + "\n" + tail)
    with open(os.path.join(run_dir, "states.csv" + suffix), "w") as f:
        f.write("\n".join(states) + "\n")
    if summary:
        with open(os.path.join(run_dir, "summary.json"), "w") as f:
            json.dump({"n": 1024, "kappa": 1000.0,
                       "stages": [{"index": 1, "kind": "src"},
                                  {"index": 2, "kind": "creep"},
                                  {"index": 3, "kind": "sic"}]}, f)


def run(*args, env=None):
    """Run the plotter; return the CompletedProcess."""
    return subprocess.run([PYTHON, SCRIPT, *args], capture_output=True,
                          text=True, env=env, timeout=300)


def pngs(run_dir):
    """Sorted names of the .png files in run_dir."""
    return sorted(n for n in os.listdir(run_dir) if n.endswith(".png"))


def png_size(path):
    """Check the PNG signature and return (width, height) from IHDR."""
    with open(path, "rb") as f:
        head = f.read(24)
    check(head[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG signature")
    check(head[12:16] == b"IHDR", f"{path}: first chunk is not IHDR")
    return struct.unpack(">II", head[16:24])


def read(path):
    """The bytes of a file."""
    with open(path, "rb") as f:
        return f.read()


def main():
    """Run every check in turn."""
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = os.path.join(tmp, "run")
        write_run(run_dir)

        # Basic run: one PNG per biaxial stage, paths printed, no leftovers.
        res = run(run_dir)
        check(res.returncode == 0, f"exit code {res.returncode}, stderr: {res.stderr}")
        check(pngs(run_dir) == ["stage1_src.png", "stage3_sic.png"],
              f"wrong PNGs written: {pngs(run_dir)}")
        check(not [n for n in os.listdir(run_dir) if ".tmp" in n],
              f"leftover temporary files: {os.listdir(run_dir)}")
        expected = [os.path.join(run_dir, n) for n in ("stage1_src.png", "stage3_sic.png")]
        check(res.stdout.split() == expected, f"stdout should list {expected}: {res.stdout!r}")
        for name in ("stage1_src.png", "stage3_sic.png"):
            size = png_size(os.path.join(run_dir, name))
            check(size == (960, 960), f"{name}: size {size}, expected 960x960")
        first = {n: read(os.path.join(run_dir, n)) for n in pngs(run_dir)}
        check(first["stage1_src.png"] != first["stage3_sic.png"],
              "stage 1 and stage 3 plots are identical")

        # Deterministic: a second run, with a fresh matplotlib cache, gives
        # the same bytes.
        env = dict(os.environ, MPLCONFIGDIR=os.path.join(tmp, "mplcache"))
        res = run(run_dir, env=env)
        check(res.returncode == 0, f"second run: exit code {res.returncode}: {res.stderr}")
        for name, data in first.items():
            check(read(os.path.join(run_dir, name)) == data,
                  f"{name}: second run is not byte-identical")

        # --dpi changes the pixel size.
        dpi_dir = os.path.join(tmp, "dpi")
        write_run(dpi_dir)
        res = run(dpi_dir, "--dpi", "50")
        check(res.returncode == 0, f"--dpi 50: exit code {res.returncode}: {res.stderr}")
        size = png_size(os.path.join(dpi_dir, "stage1_src.png"))
        check(size == (320, 320), f"--dpi 50: size {size}, expected 320x320")

        # --stage 3 writes only stage 3.
        one_dir = os.path.join(tmp, "one")
        write_run(one_dir)
        res = run(one_dir, "--stage", "3")
        check(res.returncode == 0, f"--stage 3: exit code {res.returncode}: {res.stderr}")
        check(pngs(one_dir) == ["stage3_sic.png"], f"--stage 3 wrote {pngs(one_dir)}")
        check(read(os.path.join(one_dir, "stage3_sic.png")) == first["stage3_sic.png"],
              "--stage 3 plot differs from the full run's")

        # Only .partial files: read them.
        part_dir = os.path.join(tmp, "partial")
        write_run(part_dir, partial=True)
        check(not os.path.exists(os.path.join(part_dir, "series.csv")), "setup: series.csv")
        res = run(part_dir)
        check(res.returncode == 0, f".partial: exit code {res.returncode}: {res.stderr}")
        check(pngs(part_dir) == ["stage1_src.png", "stage3_sic.png"],
              f".partial: wrote {pngs(part_dir)}")
        check(read(os.path.join(part_dir, "stage3_sic.png")) == first["stage3_sic.png"],
              ".partial: stage 3 plot differs from the one of the complete files")

        # The states are drawn: without states.csv stage 3 changes, stage 1
        # (which has no states) does not.
        nostates_dir = os.path.join(tmp, "nostates")
        write_run(nostates_dir)
        os.remove(os.path.join(nostates_dir, "states.csv"))
        res = run(nostates_dir)
        check(res.returncode == 0, f"no states: exit code {res.returncode}: {res.stderr}")
        check(read(os.path.join(nostates_dir, "stage3_sic.png")) != first["stage3_sic.png"],
              "stage 3 plot is the same with and without states.csv")
        check(read(os.path.join(nostates_dir, "stage1_src.png")) == first["stage1_src.png"],
              "stage 1 plot depends on the states of stage 3")

        # No summary.json: kinds unknown, every stage plotted as "stage".
        bare_dir = os.path.join(tmp, "bare")
        write_run(bare_dir, summary=False)
        res = run(bare_dir)
        check(res.returncode == 0, f"no summary: exit code {res.returncode}: {res.stderr}")
        check(pngs(bare_dir) == ["stage1_stage.png", "stage2_stage.png", "stage3_stage.png"],
              f"no summary: wrote {pngs(bare_dir)}")

        # A stage without finite points is skipped with a message; a header-only
        # states.csv and a single-row stage are fine.
        odd_dir = os.path.join(tmp, "odd")
        os.makedirs(odd_dir)
        with open(os.path.join(odd_dir, "series.csv"), "w") as f:
            f.write(",".join(COLUMNS) + "\n" + row(1, 3, 0.2) + "\n"
                    + row(2, 4, float("nan"), eps2=float("nan")) + "\n")
        with open(os.path.join(odd_dir, "states.csv"), "w") as f:
            f.write(",".join(COLUMNS + ["steps_to_equilibrium"]) + "\n")
        res = run(odd_dir)
        check(res.returncode == 0, f"odd: exit code {res.returncode}: {res.stderr}")
        check(pngs(odd_dir) == ["stage1_stage.png"], f"odd: wrote {pngs(odd_dir)}")
        check("stage 2" in res.stderr, f"odd: no skip message for stage 2: {res.stderr!r}")

        # Nothing to plot: exit 0 with a note.
        empty_dir = os.path.join(tmp, "empty")
        os.makedirs(empty_dir)
        with open(os.path.join(empty_dir, "series.csv"), "w") as f:
            f.write(",".join(COLUMNS) + "\n")
        res = run(empty_dir)
        check(res.returncode == 0, f"header only: exit code {res.returncode}: {res.stderr}")
        check(pngs(empty_dir) == [] and res.stderr.strip(),
              f"header only: wrote {pngs(empty_dir)}, stderr {res.stderr!r}")

        # Missing DIR, or DIR without a series: exit 2 naming the path.
        missing = os.path.join(tmp, "does-not-exist")
        res = run(missing)
        check(res.returncode == 2, f"missing DIR: exit code {res.returncode}")
        check(missing in res.stderr, f"missing DIR: stderr does not name it: {res.stderr!r}")
        noseries = os.path.join(tmp, "noseries")
        os.makedirs(noseries)
        shutil.copy(os.path.join(run_dir, "summary.json"), noseries)
        res = run(noseries)
        check(res.returncode == 2, f"no series.csv: exit code {res.returncode}")
        check(noseries in res.stderr, f"no series.csv: stderr does not name it: {res.stderr!r}")
    print("test_plot_stage: all checks passed")


if __name__ == "__main__":
    main()
