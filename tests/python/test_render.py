#!/usr/bin/python3
"""Self-checking test of python/render.py (plain script, no pytest).

Run: /usr/bin/python3 tests/python/test_render.py
Writes hand-made render data (a periodic cell with contacts inside, across an
edge and across a corner; a walled box), draws them as PNG, SVG and PDF and
checks the picture sizes, the number of drawn contact segments (in the
summary line and in the SVG itself), the periodic images of the disks, and
that a failing picture leaves no file. Exits nonzero at the first failure.
"""
import os
import re
import struct
import subprocess
import sys
import tempfile

import h5py
import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(REPO, "python", "render.py")
PYTHON = "/usr/bin/python3"


def check(condition, message):
    if not condition:
        print(f"FAIL: {message}", file=sys.stderr)
        sys.exit(1)


def write_data(path, x, y, r, contacts, periodic=True, box=(0.0, 4.0, 0.0, 4.0), walls=()):
    """contacts: (i, j, fn, sliding), the branch vector taken to the nearest
    image of j; walls: (grain, x, y, fn) contact points on walls."""
    x, y, r = (np.asarray(v, float) for v in (x, y, r))
    lx, ly = box[1] - box[0], box[3] - box[2]
    ci, cj, bx, by, fn, sl = [], [], [], [], [], []
    for i, j, f, s in contacts:
        dx, dy = x[j] - x[i], y[j] - y[i]
        if periodic:
            dx -= lx * round(dx / lx)
            dy -= ly * round(dy / ly)
        ci.append(i), cj.append(j), bx.append(dx), by.append(dy), fn.append(f), sl.append(s)
    with h5py.File(path, "w") as h:
        h["x"], h["y"], h["radius"] = x, y, r
        h["theta"] = np.linspace(-1, 1, len(x))
        h["omega"] = np.zeros(len(x))
        h["speed"] = np.linspace(0, 1, len(x))
        h["rattler"] = np.array([k == len(x) - 1 for k in range(len(x))], np.uint8)
        h["contact_i"] = np.array(ci, np.uint32)
        h["contact_j"] = np.array(cj, np.uint32)
        h["contact_bx"], h["contact_by"] = np.array(bx), np.array(by)
        h["contact_fn"], h["contact_ft"] = np.array(fn), np.zeros(len(fn))
        h["contact_sliding"] = np.array(sl, np.uint8)
        h["wall_grain"] = np.array([w[0] for w in walls], np.uint32)
        h["wall_index"] = np.zeros(len(walls), np.int64)
        h["wall_x"] = np.array([w[1] for w in walls], float)
        h["wall_y"] = np.array([w[2] for w in walls], float)
        h["wall_fn"] = np.array([w[3] for w in walls], float)
        h["wall_sliding"] = np.zeros(len(walls), np.uint8)
        for k, v in zip(("box_x0", "box_x1", "box_y0", "box_y1"), box):
            h.attrs[k] = v
        h.attrs["periodic"] = np.int64(1 if periodic else 0)
        h.attrs["n"] = np.int64(len(x))
        for k, v in (("phi", 0.8), ("z", 3.5), ("x0", 0.1), ("q", 0.25), ("eps2", 0.01), ("mu", 0.5)):
            h.attrs[k] = v
        h.attrs["source"] = "hand-made.h5"
        h.attrs["label"] = "test"


def render(args):
    return subprocess.run([PYTHON, SCRIPT] + args, capture_output=True, text=True)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    check(head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG")
    return struct.unpack(">II", head[16:24])


def svg_contact_paths(path):
    """Paths of the contact LineCollection in matplotlib's SVG."""
    text = open(path).read()
    m = re.search(r'<g id="LineCollection_1">(.*?)</g>\s*</g>|<g id="LineCollection_1">(.*?)</g>',
                  text, re.S)
    check(m is not None, "no LineCollection in the SVG")
    return len(re.findall(r"<path ", m.group(1) or m.group(2)))


def summary_number(out, what):
    m = re.search(r"(\d+) " + what, out)
    check(m is not None, f"'{what}' not in the summary: {out}")
    return int(m.group(1))


def main():
    tmp = tempfile.mkdtemp(prefix="grains_test_render_")
    # Periodic 4 x 4 cell: 0-1 inside; 2-3 across the x edge (two pieces);
    # 4-5 across the corner (three pieces: the middle one in a third tile);
    # 6 alone, a rattler-flagged grain. Disks 2, 3, 4, 5 cross edges.
    x = [1.0, 1.9, 0.3, 3.75, 0.2, 3.85, 2.5]
    y = [1.0, 1.0, 2.0, 2.0, 0.35, 3.7, 3.0]
    r = [0.5, 0.45, 0.4, 0.5, 0.45, 0.5, 0.3]
    contacts = [(0, 1, 1.0, 0), (2, 3, 2.0, 1), (4, 5, 0.5, 0)]
    data = os.path.join(tmp, "p.h5")
    write_data(data, x, y, r, contacts)
    # Check the geometry of the corner case: 4 -> 5 crosses both edges.
    check(0.2 - 0.35 < 0 and 0.35 - 0.3 > 0, "setup")

    png = os.path.join(tmp, "p.png")
    res = render(["--size", "640x480", data, png])
    check(res.returncode == 0, f"render failed: {res.stderr}")
    check(png_size(png) == (640, 480), f"PNG size {png_size(png)} instead of 640x480")
    # Segments: 1 + 2 + 3 pieces; edge crossings 1 + 2.
    check(summary_number(res.stdout, "segments") == 6, res.stdout)
    check("(3 across the edges)" in res.stdout, res.stdout)
    check(summary_number(res.stdout, "contacts") == 3, res.stdout)
    check(summary_number(res.stdout, "sliding") == 1, res.stdout)
    check(summary_number(res.stdout, "rattlers") == 1, res.stdout)
    # Disk images: 2 (x edge: one), 3 (x edge: one), 4 (x and y edges: three),
    # 5 (x and y edges: three).
    check("(8 images at the edges)" in res.stdout, res.stdout)

    svg = os.path.join(tmp, "p.svg")
    res = render(["--size", "500", "--color-by", "rotation", data, svg])
    check(res.returncode == 0, f"svg failed: {res.stderr}")
    check(svg_contact_paths(svg) == 6, f"{svg_contact_paths(svg)} contact paths in the SVG, 6 expected")
    # 500 px at 100 px per inch = 5 in = 360 pt.
    check('width="360pt"' in open(svg).read(), "SVG width is not the requested 500 px (360 pt)")

    pdf = os.path.join(tmp, "p.pdf")
    res = render(["--color-by", "velocity", data, pdf])
    check(res.returncode == 0 and open(pdf, "rb").read(5) == b"%PDF-", f"pdf failed: {res.stderr}")

    # Without contacts: no segments drawn.
    res = render(["--no-contacts", "--color-by", "none", data, os.path.join(tmp, "n.png")])
    check(res.returncode == 0 and summary_number(res.stdout, "segments") == 0, res.stdout)

    # Walls: no periodic images, the wall contacts drawn as segments too.
    wdata = os.path.join(tmp, "w.h5")
    write_data(wdata, [1.0, 1.9, 3.0], [1.0, 1.0, 3.0], [0.5, 0.45, 0.3], [(0, 1, 1.0, 0)],
               periodic=False, box=(0.5, 3.5, 0.5, 3.5), walls=[(0, 0.5, 1.0, 0.7), (0, 1.0, 0.5, 0.4)])
    res = render([wdata, os.path.join(tmp, "w.png")])
    check(res.returncode == 0, f"walls failed: {res.stderr}")
    check(summary_number(res.stdout, "segments") == 3, res.stdout)
    check("(0 images at the edges)" in res.stdout, res.stdout)

    # Failures leave nothing: an unreadable data file, an unknown format.
    bad = os.path.join(tmp, "bad.h5")
    open(bad, "w").write("not hdf5")
    out = os.path.join(tmp, "bad.png")
    res = render([bad, out])
    check(res.returncode != 0 and not os.path.exists(out), "a bad data file left a picture")
    res = render([data, os.path.join(tmp, "p.gif")])
    check(res.returncode != 0 and not os.path.exists(os.path.join(tmp, "p.gif")), "gif accepted")
    leftovers = [f for f in os.listdir(tmp) if ".tmp-" in f]
    check(not leftovers, f"temporary files left: {leftovers}")

    # Speed: 1e5 disks on a slightly compressed square lattice, 2e5 contacts.
    m = 316
    gx, gy = np.meshgrid(np.arange(m) + 0.5, np.arange(m) + 0.5)
    n = m * m
    big = os.path.join(tmp, "big.h5")
    idx = np.arange(n).reshape(m, m)
    right = np.stack([idx.ravel(), np.roll(idx, -1, 1).ravel()], 1)
    up = np.stack([idx.ravel(), np.roll(idx, -1, 0).ravel()], 1)
    pairs = [(int(a), int(b), 1.0, 0) for a, b in np.concatenate([right, up])]
    write_data(big, gx.ravel(), gy.ravel(), np.full(n, 0.505), pairs, box=(0.0, m, 0.0, m))
    import time
    t0 = time.time()
    res = render([big, os.path.join(tmp, "big.png")])
    dt = time.time() - t0
    check(res.returncode == 0, f"1e5 disks failed: {res.stderr}")
    check(summary_number(res.stdout, "contacts") == 2 * n, res.stdout)
    check(summary_number(res.stdout, "segments") == 2 * n + 2 * m, res.stdout)
    print(f"1e5 disks, 2e5 contacts rendered in {dt:.1f} s")

    sheared_cell()
    import shutil
    shutil.rmtree(tmp)
    print("test_render: all checks passed")


def sheared_cell():
    """A sheared cell (tilt T = 3, L = 10) drawn in its window: the image of a
    disk near the top enters across the bottom shifted by -T (+ L_1 to land
    in the window); a contact leaving across the top comes back across the
    bottom shifted the same way; with T = 0 the rectangle's images."""
    sys.path.insert(0, os.path.join(REPO, "python"))
    import render as rd
    x, y, r = np.array([1.0]), np.array([9.8]), np.array([0.5])
    gi, ox, oy = rd.tiles_of_disks(x, y, r, 10.0, 10.0, 3.0)
    images = sorted(zip(ox.tolist(), oy.tolist()))
    check(images == [(0.0, 0.0), (7.0, -10.0)], f"sheared images {images}")
    gi, ox, oy = rd.tiles_of_disks(x, y, r, 10.0, 10.0)
    check(sorted(zip(ox.tolist(), oy.tolist())) == [(0.0, -10.0), (0.0, 0.0)], "rectangle's images")
    seg, idx, crossings = rd.periodic_segments(np.array([5.0]), np.array([9.9]), np.array([0.0]),
                                               np.array([0.5]), 10.0, 10.0, 3.0)
    check(crossings == 1, f"crossings {crossings}")
    check(np.allclose(seg[1], [[2.0, -0.1], [2.0, 0.4]]), f"the piece across the bottom: {seg[1]}")


if __name__ == "__main__":
    main()
