#!/usr/bin/env python3
"""grains from Python (docs/python.md): prepare a sample, run a short SRC with
a live callback, plot q(eps_2), draw the force network, and compute the
softest eigenmodes of the packing's stiffness matrix.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/quickstart.py [OUT]

Writes OUT/q_eps2.png, OUT/forces.png and OUT/modes.png (OUT: results/quickstart);
about 20 s on one core. examples/python/quickstart.ipynb is the same as a notebook.
"""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse.linalg  # noqa: E402

import grains  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join("results", "quickstart")
os.makedirs(out, exist_ok=True)

# A study: 400 disks, the default contact law (kappa = 1e4, mu = 0.5), one SRC stage.
study = grains.Study.from_dict({
    "sample": {"n": 400, "seed": 1},
    "stage": [{"kind": "src", "gamma": 1e-3, "eps2_max": 0.01, "record_every": 200}],
})

# The preparation: isotropic compression of a granular gas to equilibrium.
system = grains.System(grains.Sample.from_study(study), study, preparing=True)
prep = grains.prepare(system)
print(f"prepared: {prep['steps']} steps, phi = {prep['final']['phi']:.4f}, z = {prep['final']['z']:.3f}")
prepared = system.sample()  # the packing, kept for the stiffness below

# SRC with a live callback: every row of the series kept, a line printed at
# each tenth of the stage.
rows = []
tenths = [0.1]


def live(event):
    if event["event"] == "series":
        rows.append((event["l2"], event["q"]))
    elif event["event"] == "progress" and event["fraction"] >= tenths[0]:
        tenths[0] += 0.1
        print(f"  {event['fraction']:4.0%}  q = {event['q']:.3f}  phi = {event['phi']:.4f}", flush=True)


run = grains.StageRun()
grains.run_stage(system, 1, callback=live, run=run, progress=True)
l2_0 = run.reference[1]  # (L_1^0, L_2^0, T^0): the strains' reference
eps2 = np.array([1.0 - l2 / l2_0 for l2, _ in rows])
q = np.array([qq for _, qq in rows])

fig, ax = plt.subplots(figsize=(5, 3.5))
ax.plot(eps2, q)
ax.set(xlabel=r"$\varepsilon_2$", ylabel=r"$q = (\sigma_2 - \sigma_1)/\sigma_1$", title="SRC, 400 disks")
fig.tight_layout()
fig.savefig(os.path.join(out, "q_eps2.png"), dpi=110)
print(f"q at eps_2 = {eps2[-1]:.4f}: {q[-1]:.3f}")

# The force network of the final state.
grains.render(system, ref_l2=l2_0, label="end of SRC").savefig(os.path.join(out, "forces.png"), dpi=100)

# The stiffness matrix of the prepared packing in a fixed cell (grain unknowns
# only), its symmetric part restricted to the grains that carry forces, and
# its softest eigenmodes (two rigid translations come first, at 0).
fixed = grains.System(prepared, study)
k, index = grains.stiffness(fixed)
sym = (0.5 * (k + k.T)).tocsc()
keep = np.flatnonzero(np.abs(sym.diagonal()) > 0)  # rattlers carry nothing
ks = sym[keep][:, keep]
vals, vecs = scipy.sparse.linalg.eigsh(ks, k=6, sigma=-1e-6 * abs(ks).max(), which="LM")
order = np.argsort(vals)
vals, vecs = vals[order], vecs[:, order]
print("softest eigenvalues of the stiffness (K_N units):", np.array2string(vals / study.to_dict()["contact"]["kappa"], precision=3))

mode = np.zeros(k.shape[0])
mode[keep] = vecs[:, 2]  # the softest mode after the two translations
ids = index["grain"][0::3]
pos = fixed.positions()[ids]
fig, ax = plt.subplots(figsize=(5, 5))
ax.quiver(pos[:, 0], pos[:, 1], mode[0::3], mode[1::3], angles="xy", scale_units="xy", scale=0.02)
ax.set_aspect("equal")
ax.set(title=f"softest mode, eigenvalue {vals[2]:.3g}", xlabel="x", ylabel="y")
fig.tight_layout()
fig.savefig(os.path.join(out, "modes.png"), dpi=110)
print(f"pictures: {out}/q_eps2.png, forces.png, modes.png")
