"""grains from Python (docs/python.md): studies, samples, the System and its
protocols, the static method's stiffness matrix, the run directories of
`grains run`, pictures. The same library as the command line (a pybind11
module, grains._core); arrays are numpy.

    import grains
    study = grains.Study.from_dict({"sample": {"n": 400}, "stage": [{"kind": "src", "eps2_max": 0.01}]})
    system = grains.System(grains.Sample.from_study(study), study, preparing=True)
    grains.prepare(system)
    grains.run_stage(system, 1, callback=lambda e: print(e["event"], e["q"]))
"""
import os
import tomllib

from . import _core, _toml
from ._core import (SimulationError, Sample, StageRun, Study, System, __version__, prepare,
                    run_stage, static_increment, study_keys)
from .outputs import Run, read_run, read_table

__all__ = ["Study", "Sample", "System", "StageRun", "SimulationError", "prepare", "run_stage",
           "static_increment", "stiffness", "study_keys", "run", "resume", "read_run", "read_table",
           "Run", "render", "__version__"]


def _from_dict(cls, d, overrides=()):
    """A study from a dict of sections ({"contact": {"mu": 0.3}, "stage":
    [{"kind": "sic", "dq": 0.05}]}), read by the study file's key table."""
    return cls.from_toml(_toml.dumps(d), list(overrides), "dict")


def _to_dict(self):
    """Every key of the study, defaults included ({section: {key: value}},
    "stage": a list of dicts)."""
    return tomllib.loads(self.to_toml())


Study.from_dict = classmethod(_from_dict)
Study.to_dict = _to_dict


def _study_of(study):
    if isinstance(study, Study):
        return study
    if isinstance(study, dict):
        return Study.from_dict(study)
    if isinstance(study, (str, os.PathLike)):
        return Study.from_file(os.fspath(study))
    raise TypeError(f"study: a grains.Study, a dict or the path of a study file (got {type(study).__name__})")


def stiffness(system):
    """The tangent stiffness matrix K = -dR/dq of the system's contact network
    (docs/model.md §8) as a scipy.sparse CSR matrix, and its index map: a dict
    of arrays "grain" (stable id, -1 for a cell or wall unknown), "component"
    (0 x, 1 y, 2 rotation; -1), "names" ("x", "y", "t", "eps1", "eps2",
    "tau", "wall0".."wall3"), and "contacts" (their number). Rows and columns
    are the unknowns: 3 per grain (in the library's internal order, mapped to
    ids by "grain"), then the stress-controlled cell sides, tilt or walls."""
    import numpy as np
    import scipy.sparse

    d = _core.stiffness_data(system)
    k = scipy.sparse.csr_matrix((d["data"], d["indices"], d["indptr"]), shape=d["shape"])
    index = {"grain": d["grain"], "component": d["component"], "names": np.array(d["names"]),
             "contacts": d["contacts"]}
    return k, index


def _finish(rc, out):
    if rc == 0:
        return Run(out)
    if rc == 130:
        raise KeyboardInterrupt(f"grains: interrupted; the checkpoint is in {out} (grains.resume({out!r}))")
    summary = os.path.join(out, "summary.json")
    why = ""
    if os.path.isfile(summary):
        import json

        why = json.load(open(summary)).get("error", "")
    raise SimulationError(f"grains: the run in {out} failed{': ' + why if why else ''} (see {out}/log.txt)")


def run(study, out, force=False, quiet=True, pictures=True, checkpoint_every=600.0):
    """A whole study, as `grains run STUDY --out OUT` does it (the same tables,
    byte for byte): study a grains.Study, a dict or a study file. Ctrl-C
    writes a checkpoint and raises KeyboardInterrupt (grains.resume goes on);
    a run that fails raises SimulationError. Returns the Run."""
    s = _study_of(study)
    return _finish(_core._run(s, os.fspath(out), force, quiet, pictures, checkpoint_every), os.fspath(out))


def resume(out, quiet=True, pictures=True, checkpoint_every=600.0):
    """`grains resume OUT`: an interrupted run continued from its checkpoint."""
    return _finish(_core._resume(os.fspath(out), quiet, pictures, checkpoint_every), os.fspath(out))


def render(what, color_by="force", contacts=True, size="", label="", ref_l2=float("nan")):
    """A picture of a state as a matplotlib Figure, drawn as `grains render`
    draws it: what is a System, a Sample, or the path of a sample or snapshot
    file (.h5). color_by: "force", "rotation", "velocity" or "none"."""
    from . import _render

    if color_by not in ("force", "rotation", "velocity", "none"):
        raise ValueError(f"color_by = {color_by!r}: must be one of \"force\", \"rotation\", \"velocity\", \"none\"")
    if isinstance(what, (str, os.PathLike)):
        d = _core.render_file_data(os.fspath(what))
    else:
        system = what if isinstance(what, System) else System(what)
        d = _core.render_data(system, ref_l2, label)
    fig, _ = _render.draw(d, color_by, contacts, size)
    return fig
