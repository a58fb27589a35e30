"""The Python module grains (docs/python.md), run by ctest as python.api:
PYTHONPATH holds build/python, GRAINS_BIN the command line of the same build."""
import _thread
import filecmp
import json
import os
import signal
import subprocess
import threading

import numpy as np
import pytest

import grains

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
GRAINS_BIN = os.environ.get("GRAINS_BIN", os.path.join(REPO, "build", "bin", "grains"))

SMALL = {"sample": {"n": 150, "seed": 3}, "integration": {"threads": 1},
         "stage": [{"kind": "src", "gamma": 1e-3, "eps2_max": 0.002, "record_every": 500}]}


@pytest.fixture(scope="module")
def prepared():
    study = grains.Study.from_dict(SMALL)
    system = grains.System(grains.Sample.from_study(study), study, preparing=True)
    result = grains.prepare(system)
    assert result["equilibrium"]
    return study, system.sample()


def fresh(prepared):
    study, sample = prepared
    return grains.System(sample, study)


# ---------------------------------------------------------------- studies

def test_study_from_file_toml_and_dict_agree():
    path = os.path.join(REPO, "examples", "src.toml")
    a = grains.Study.from_file(path)
    b = grains.Study.from_toml(open(path).read())
    assert a == b
    c = grains.Study.from_dict(a.to_dict())
    assert c == a
    assert grains.Study.from_toml(a.to_toml()) == a  # to_toml round-trips
    assert a.n_stages == 1 and a.stage_kinds == ["src"]
    d = a.to_dict()
    assert d["sample"]["n"] == 1400 and d["stage"][0]["gamma"] == 1e-4
    assert d["contact"]["lever_arm"] == "radius"  # the defaults are written too


def test_study_defaults_and_overrides():
    s = grains.Study()
    assert s.to_dict()["contact"]["mu"] == 0.5
    t = s.with_overrides(["contact.mu=0.3", "stage.1.eps2_max=0.01"])
    assert t.to_dict()["contact"]["mu"] == 0.3 and t.to_dict()["stage"][0]["eps2_max"] == 0.01
    assert s.to_dict()["contact"]["mu"] == 0.5  # a copy
    keys = grains.study_keys()
    mu = [k for k in keys if k["section"] == "contact" and k["name"] == "mu"][0]
    assert mu["allowed"] == "[0, 100]" and mu["type"] == "float"


def test_bad_study_input_names_the_key_value_and_range():
    with pytest.raises(ValueError, match=r"contact\.mu = -1.*\[0, 100\]"):
        grains.Study.from_dict({"contact": {"mu": -1.0}})
    with pytest.raises(ValueError, match=r"contact\.nonsense"):
        grains.Study.from_dict({"contact": {"nonsense": 1}})
    with pytest.raises(ValueError, match=r"stage\.1\.kind"):
        grains.Study.from_dict({"stage": [{"kind": "bogus"}]})
    with pytest.raises(ValueError):
        grains.Study.from_dict({"contact": {"mu": {"nested": 1}}})
    with pytest.raises(ValueError, match="no-such-file"):
        grains.Study.from_file("/no-such-file.toml")


# ---------------------------------------------------------------- samples

def test_gas_arrays_shapes_dtypes_and_views(tmp_path):
    s = grains.Sample.gas(50, 0.2, 7)
    assert s.n == 50 and not s.walls
    for name in ("x", "y", "radius", "vx", "vy", "omega", "theta"):
        a = getattr(s, name)
        assert a.shape == (50,) and a.dtype == np.float64
    assert np.all(s.x >= 0) and np.all(s.x < s.lx) and np.all(s.y < s.ly)
    s.vx[:] = 0.5  # a view: the sample itself changes
    assert np.all(s.vx == 0.5)
    walls = grains.Sample.gas(30, boundary="walls")
    assert walls.walls and len(walls.wall_position) == 4
    with pytest.raises(ValueError, match=r"phi = 0\.7"):
        grains.Sample.gas(50, 0.7)
    with pytest.raises(ValueError, match="boundary"):
        grains.Sample.gas(50, boundary="sphere")


def test_samples_round_trip_through_both_formats(prepared, tmp_path):
    _, s = prepared
    assert len(s.contact_i) > 0 and s.contact_i.dtype == np.uint32
    for ext in ("h5", "txt"):
        p = tmp_path / f"s.{ext}"
        s.write(p)
        t = grains.Sample.read(p)
        assert t.n == s.n
        np.testing.assert_array_equal(t.radius, s.radius)
        np.testing.assert_allclose(t.x, s.x, rtol=0, atol=0 if ext == "h5" else 1e-14)
        if ext == "h5":  # bit for bit; the text format has positions and radii only
            np.testing.assert_array_equal(t.vx, s.vx)
            np.testing.assert_array_equal(t.contact_ft, s.contact_ft)
    with pytest.raises(ValueError, match=r"\.h5"):
        s.write(tmp_path / "s.csv")
    with pytest.raises(FileNotFoundError, match="missing.h5"):
        grains.Sample.read(tmp_path / "missing.h5")
    (tmp_path / "bad.h5").write_text("not HDF5")
    with pytest.raises(OSError, match="bad.h5"):
        grains.Sample.read(tmp_path / "bad.h5")


# ---------------------------------------------------------------- the system

def test_system_arrays_measurements_and_contacts(prepared):
    study, sample = prepared
    system = fresh(prepared)
    n = sample.n
    assert system.positions().shape == (n, 2) and system.velocities().shape == (n, 2)
    assert system.forces().shape == (n, 2) and system.radius().shape == (n,)
    np.testing.assert_array_equal(system.radius(), sample.radius)  # id order
    np.testing.assert_array_equal(system.positions(), np.column_stack([sample.x, sample.y]))
    walled = grains.System(grains.Sample.gas(40, boundary="walls", seed=2))
    ws = walled.sample()
    np.testing.assert_array_equal(walled.positions(), np.column_stack([ws.x, ws.y]))  # real, not fractional
    assert walled.positions()[:, 0].max() > 1.5
    m = system.measure()
    for k in ("phi", "z", "x0", "xs", "ec", "f2", "sigma1", "sigma2", "sigma12", "q", "p", "contacts", "t",
              "rattlers", "tilt", "inertial"):
        assert k in m
    assert isinstance(m["contacts"], int) and isinstance(m["step"], int) and isinstance(m["phi"], float)
    assert m["phi"] > 0.8 and abs(m["p"] - 1.0) < 1e-3
    # The net forces: equal and opposite pairs (no external force) summing to
    # zero, of the size of the measured f_2 (elastic only: within 50%).
    f = system.forces()
    assert np.abs(f.sum(axis=0)).max() < 1e-12 and np.abs(f).max() > 0.0
    assert np.sqrt((f ** 2).sum(axis=1).mean()) == pytest.approx(m["f2"] * m["p"], rel=0.5)
    s = system.stress()
    assert s.shape == (2, 2) and s[0, 1] == s[1, 0]
    assert s[0, 0] == pytest.approx(m["sigma1"]) and s[1, 1] == pytest.approx(m["sigma2"])
    c = system.contacts()
    nc = len(c["i"])
    assert nc == m["contacts"]
    assert c["branch"].shape == (nc, 2) and c["fn"].shape == (nc,) and c["sliding"].dtype == bool
    assert np.all(c["fn"] > 0) and np.all(c["i"] != c["j"])
    # The branch vector's length is the sum of the radii less the overlap.
    r = sample.radius
    overlap = r[c["i"]] + r[c["j"]] - np.linalg.norm(c["branch"], axis=1)
    assert np.all(overlap > 0) and np.all(overlap < 0.01)
    np.testing.assert_allclose(np.linalg.norm(c["normal"], axis=1), 1.0)
    # The static stress is the Love-Weber sum of these forces.
    f = c["fn"][:, None] * c["normal"] + c["ft"][:, None] * np.column_stack([-c["normal"][:, 1], c["normal"][:, 0]])
    area = m["l1"] * m["l2"]
    sigma = np.einsum("ca,cb->ab", f, c["branch"]) / area
    np.testing.assert_allclose(0.5 * (sigma + sigma.T), s, rtol=0, atol=1e-10)  # its symmetric part
    assert c["rattler"].shape == (n,) and int(c["rattler"].sum()) == m["rattlers"]


def test_stepping_changing_the_cell_and_the_forces(prepared):
    system = fresh(prepared)
    t0, n0 = system.time, system.steps
    assert system.run(100) == 100 and system.steps == n0 + 100
    assert system.time == pytest.approx(t0 + 100 * system.dt)
    system.set_side(2, "strain", -1e-3)  # axis 2 shortened at a rate of 1e-3 / tau
    system.set_side(1, "stress", 1.0)
    l2 = system.cell["lengths"][1]
    system.run(1000)
    assert system.cell["lengths"][1] == pytest.approx(l2 * np.exp(-1e-3 * 1000 * system.dt), rel=1e-6)
    assert system.cell["controls"] == ("stress", "strain")
    system.set_tilt("strain", 0.0)
    assert system.cell["tilt_control"] == "strain"
    n = system.n
    fx = np.zeros(n)
    fx[0] = 1e-3
    system.set_external_forces(fx, np.zeros(n))
    with pytest.raises(ValueError, match="fx"):
        system.set_external_forces(np.zeros(n + 1), np.zeros(n))
    system.mu = 0.2
    assert system.mu == 0.2
    with pytest.raises(ValueError, match="mu = -0.5"):
        system.mu = -0.5
    with pytest.raises(ValueError, match="axis"):
        system.set_side(3, "stress", 1.0)
    with pytest.raises(ValueError, match="control"):
        system.set_side(1, "loose", 1.0)


def test_damping_tilt_and_cell(prepared):
    system = fresh(prepared)
    assert system.zeta == 1.0
    system.zeta = 0.2
    assert system.zeta == 0.2
    with pytest.raises(ValueError, match="zeta = 2"):
        system.zeta = 2.0
    system.set_tilt("stress", 0.0)
    c = system.cell
    assert c["tilt_control"] == "stress" and c["target_shear"] == 0.0 and not c["walls"]
    walled = grains.System(grains.Sample.gas(40, boundary="walls"))
    with pytest.raises(ValueError, match="walled box"):
        walled.set_tilt("stress", 0.0)
    with pytest.raises(ValueError, match="periodic"):
        walled.set_side(1, "stress", 1.0)


def test_instability_raises_simulation_error():
    s = grains.Sample.gas(30, 0.2, 2)
    study = grains.Study.from_dict({"integration": {"dt_factor": 1.0}})  # far too large a step
    system = grains.System(s, study)
    system.set_side(1, "strain", -50.0)
    system.set_side(2, "strain", -50.0)
    with pytest.raises(grains.SimulationError):
        system.run(200000)


def test_a_long_run_is_interrupted_after_a_completed_step(prepared):
    system = fresh(prepared)
    n0 = system.steps
    timer = threading.Timer(0.5, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        system.run(100_000_000)
    timer.join()
    made = system.steps - n0
    assert 0 < made < 100_000_000
    m = system.measure()  # a consistent state: it measures and goes on
    assert np.isfinite(m["ec"]) and system.run(10) == 10


# ---------------------------------------------------------------- protocols

def test_preparation_callback_and_stop():
    study = grains.Study.from_dict({"sample": {"n": 100, "seed": 5}, "integration": {"threads": 1}})
    system = grains.System(grains.Sample.from_study(study), study, preparing=True)
    records = []

    def cb(m):
        records.append(m)
        return len(records) < 3

    r = grains.prepare(system, cb)
    assert r["interrupted"] and not r["equilibrium"] and r["final"] is None and len(records) == 3
    assert records[0]["step"] < records[-1]["step"]


def test_stage_with_callback_stopped_and_continued_equals_uninterrupted(prepared):
    study, _ = prepared
    whole = fresh(prepared)
    events = []
    assert grains.run_stage(whole, 1, callback=events.append) == "done"
    kinds = {e["event"] for e in events}
    assert "series" in kinds and "snapshot" in kinds
    q = [e["q"] for e in events if e["event"] == "series"]
    assert q[-1] > 0.3

    part = fresh(prepared)
    run = grains.StageRun()
    seen = []

    def stop_soon(e):
        seen.append(e)
        return len(seen) < 4

    assert grains.run_stage(part, 1, callback=stop_soon, run=run) == "interrupted"
    assert not run.done and run.steps > 0
    assert grains.run_stage(part, 1, run=run) == "done" and run.done
    np.testing.assert_array_equal(part.positions(), whole.positions())  # the same bits
    a, b = part.measure(), whole.measure()
    assert a.keys() == b.keys() and all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)
    with pytest.raises(ValueError, match="index = 2"):
        grains.run_stage(part, 2)


def test_ctrl_c_stops_a_stage_after_a_completed_step_and_it_continues(prepared):
    study, sample = prepared
    long = study.with_overrides(["stage.1.gamma=1e-5"])  # a long stage: 200 tau
    whole = grains.System(sample, long)
    assert grains.run_stage(whole, 1) == "done"
    part = grains.System(sample, long)
    run = grains.StageRun()
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        grains.run_stage(part, 1, run=run)
    timer.join()
    assert 0 < run.steps and not run.done
    assert grains.run_stage(part, 1, run=run) == "done"
    np.testing.assert_array_equal(part.positions(), whole.positions())


def test_ctrl_c_stops_a_preparation():
    study = grains.Study.from_dict({"sample": {"n": 300, "seed": 2}, "integration": {"threads": 1}})
    system = grains.System(grains.Sample.from_study(study), study, preparing=True)
    timer = threading.Timer(0.2, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        grains.prepare(system)
    timer.join()
    assert system.steps > 0 and np.isfinite(system.measure()["p"])


def test_stages_chained_as_grains_run_chains_them(tmp_path):
    # Loading by SIC to q = 0.2, then unloading to 0.1: the second staircase
    # starts at the first one's last target, the strains from the first
    # stage's reference, and the states are those of grains run.
    d = {"sample": {"n": 150, "seed": 3}, "integration": {"threads": 1},
         "stage": [{"kind": "sic", "dq": 0.1, "q_max": 0.2}, {"kind": "sic", "dq": -0.05, "q_min": 0.1}]}
    study = grains.Study.from_dict(d)
    ran = grains.run(study, tmp_path / "run", pictures=False)
    system = grains.System(grains.Sample.from_study(study), study, preparing=True)
    assert grains.prepare(system)["equilibrium"]
    states = []
    keep = lambda e: states.append(e) if e["event"] == "state" else None  # noqa: E731
    first = grains.StageRun()
    assert grains.run_stage(system, 1, callback=keep, run=first) == "done"
    assert first.q_target == pytest.approx(0.2)
    second = grains.StageRun()
    assert grains.run_stage(system, 2, callback=keep, run=second, reference=first.reference,
                            q_prev=first.q_target) == "done"
    assert [round(e["q_target"], 9) for e in states] == [0.1, 0.2, 0.15, 0.1]
    np.testing.assert_array_equal([e["q_target"] for e in states], ran.states["q_target"])
    np.testing.assert_array_equal([e["phi"] for e in states], ran.states["phi"])


def test_an_exception_in_the_callback_stops_the_stage_and_is_raised(prepared):
    system = fresh(prepared)

    def boom(e):
        raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        grains.run_stage(system, 1, callback=boom)


# ---------------------------------------------------------------- the static method

def test_stiffness_matrix_and_a_static_increment(prepared):
    system = fresh(prepared)
    # (a sample carries no controls: the sides and the tilt stress controlled, as prepared)
    system.set_side(1, "stress", 1.0)
    system.set_side(2, "stress", 1.0)
    system.set_tilt("stress", 0.0)
    k, index = grains.stiffness(system)
    n = system.n
    assert k.shape[0] == k.shape[1] == 3 * n + 3  # two sides and the tilt (sigma_12 held)
    assert list(index["names"][-3:]) == ["eps1", "eps2", "tau"]
    assert sorted(index["grain"][: 3 * n : 3]) == list(range(n))
    # A rigid translation of every grain along x costs no force.
    t = np.zeros(k.shape[0])
    t[0 : 3 * n : 3] = 1.0
    assert np.abs(k @ t).max() < 1e-9 * abs(k).max()
    # An elastic packing: its symmetric part is nearly all of it.
    sym = 0.5 * (k + k.T)
    assert abs(k - sym).max() < 0.05 * abs(k).max()
    q0 = system.measure()["q"]
    r = grains.static_increment(system, 0.0, 0.01)
    assert r["converged"], r["message"]
    assert system.measure()["q"] == pytest.approx(q0 + 0.01, abs=2e-4)


# ---------------------------------------------------------------- whole runs

def run_dir_tables(d):
    return sorted(f for f in os.listdir(d) if f.endswith(".csv"))


def test_a_study_from_python_and_from_grains_run_gives_the_same_bytes(tmp_path):
    study = grains.Study.from_dict(SMALL)
    (tmp_path / "study.toml").write_text(study.to_toml())
    cli = tmp_path / "cli"
    subprocess.run([GRAINS_BIN, "run", str(tmp_path / "study.toml"), "--out", str(cli), "-q", "--no-pictures"],
                   check=True)
    run = grains.run(study, tmp_path / "py", pictures=False)
    assert run.complete and {"preparation", "series"} <= set(run.tables)
    for f in run_dir_tables(cli):
        assert filecmp.cmp(cli / f, tmp_path / "py" / f, shallow=False), f
    a, b = json.load(open(cli / "summary.json")), run.summary
    a.pop("wall_seconds"), b.pop("wall_seconds")
    assert a == b
    s = run.stage(1)
    assert s["eps2"].dtype == np.float64 and s["stage"].dtype == np.int64
    assert s["eps2"][-1] == pytest.approx(0.002, abs=1e-4) and len(s["q"]) == len(s["eps2"])
    assert run.snapshots and all(p.endswith(".h5") for p in run.snapshots)
    t = grains.read_table(cli / "series.csv")
    assert set(t) == set(run.series) and len(t["q"]) == len(run.series["q"])
    with pytest.raises(ValueError, match="--force"):
        grains.run(study, tmp_path / "py")  # nothing overwritten without being asked
    with pytest.raises(FileNotFoundError):
        grains.read_run(tmp_path / "nothing")
    assert grains.run(study, tmp_path / "py", force=True, pictures=False).complete


def test_a_failed_run_raises_simulation_error_with_its_diagnosis(tmp_path):
    study = grains.Study.from_dict({**SMALL, "integration": {"threads": 1, "dt_factor": 0.6}})
    with pytest.raises(grains.SimulationError, match="too large for the stiffness"):
        grains.run(study, tmp_path / "unstable", pictures=False)


def test_an_interrupted_run_resumes_to_the_same_bytes(tmp_path):
    study = grains.Study.from_dict({**SMALL, "stage": [{"kind": "src", "gamma": 1e-4, "eps2_max": 0.01,
                                                         "record_every": 2000}]})
    whole = grains.run(study, tmp_path / "whole", pictures=False)  # (about 2 s)
    timer = threading.Timer(0.8, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt, match="resume"):
        grains.run(study, tmp_path / "cut", pictures=False)
    timer.join()
    assert os.path.exists(tmp_path / "cut" / "checkpoint.h5")
    assert not grains.read_run(tmp_path / "cut").complete
    done = grains.resume(tmp_path / "cut", pictures=False)
    assert done.complete
    for f in run_dir_tables(whole.path):
        assert filecmp.cmp(os.path.join(whole.path, f), os.path.join(done.path, f), shallow=False), f


# ---------------------------------------------------------------- pictures

def test_render_a_system_a_sample_and_a_file(prepared, tmp_path):
    import matplotlib.figure

    system = fresh(prepared)
    for what in (system, system.sample()):
        fig = grains.render(what, color_by="velocity")
        assert isinstance(fig, matplotlib.figure.Figure)
    path = tmp_path / "s.h5"
    system.sample().write(path)
    fig = grains.render(path, contacts=False)
    assert isinstance(fig, matplotlib.figure.Figure)
    with pytest.raises(ValueError, match="color_by"):
        grains.render(system, color_by="rainbow")
