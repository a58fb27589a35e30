#!/usr/bin/env python3
"""Pictures of packings and force networks, from the render data that
`grains render` and `grains run` write (docs/file-formats.md, "render data").

usage: render.py [--color-by force|rotation|velocity|none] [--no-contacts]
                 [--size W | WxH] DATA.h5 PICTURE [DATA.h5 PICTURE ...]

Draws the cell (periodic) or the walls, every disk at its true size, the
contacts as segments between centres with widths proportional to the normal
force (sliding contacts in another colour), rattlers pale, a colour bar or a
legend, and a caption (n, Phi, z, x0, q, eps_2). In a periodic cell, disks
and contacts that cross an edge are drawn on both sides, cut at the edge, so
that the picture tiles. Everything goes through matplotlib collections (one
draw call per kind), fast enough for 1e5 disks. The format follows the
picture's extension (.png, .svg, .pdf); each picture is written atomically.
Prints one summary line per picture. Debian's matplotlib: /usr/bin/python3.
"""
import argparse
import os
import sys

import h5py
import numpy as np

import matplotlib

if __name__ == "__main__":  # (imported as grains._render: the caller's backend)
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

DPI = 100
GRAIN = "#c8c8c8"       # disks (color-by force or none)
RATTLER = "#efefef"     # rattlers: pale, whatever the colouring
SLIDING = "#00a0a0"     # sliding contacts
CONTACT = "#202020"     # contacts when the disks carry the colours
FORCE_CMAP = "inferno_r"


def read(path):
    with h5py.File(path, "r") as f:
        d = {k: f[k][()] for k in f.keys()}
        d.update({k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()})
    return d


def tiles_of_disks(x, y, r, lx, ly, tilt=0.0):
    """Offsets (dx, dy) and grain indices of every periodic image of a disk
    that reaches into the cell: each disk once, plus its images across the
    edges it crosses (corners: three). A sheared cell (tilt T: the image
    above is shifted by (T, L_2)) is drawn in the window [0, L_1) x [0, L_2),
    as valid a cell of its lattice as the parallelogram: there the images
    across the top and bottom edges are shifted by -+T as well."""
    if tilt != 0.0:
        return sheared_tiles_of_disks(x, y, r, lx, ly, tilt)
    idx, dx, dy = [np.arange(len(x))], [np.zeros(len(x))], [np.zeros(len(x))]
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            if sx == 0 and sy == 0:
                continue
            ox, oy = sx * lx, sy * ly
            hit = np.ones(len(x), bool)
            if sx == 1:
                hit &= x - r < 0.0
            if sx == -1:
                hit &= x + r > lx
            if sy == 1:
                hit &= y - r < 0.0
            if sy == -1:
                hit &= y + r > ly
            k = np.nonzero(hit)[0]
            idx.append(k)
            dx.append(np.full(len(k), ox))
            dy.append(np.full(len(k), oy))
    return np.concatenate(idx), np.concatenate(dx), np.concatenate(dy)


def lattice_shifts(lx, ly, tilt):
    """The translations of a sheared cell's lattice that can bring a disk or
    a contact near the window into it: k_x (L_1, 0) + k_y (T, L_2), |T| <= L_1."""
    return [(kx * lx + ky * tilt, ky * ly) for ky in (-1, 0, 1) for kx in (-2, -1, 0, 1, 2)
            if (kx, ky) != (0, 0)]


def sheared_tiles_of_disks(x, y, r, lx, ly, tilt):
    """tiles_of_disks for a sheared cell: every image (x + dx, y + dy) whose
    disk reaches into the window."""
    idx, dx, dy = [np.arange(len(x))], [np.zeros(len(x))], [np.zeros(len(x))]
    for ox, oy in lattice_shifts(lx, ly, tilt):
        hit = (x + ox - r < lx) & (x + ox + r > 0.0) & (y + oy - r < ly) & (y + oy + r > 0.0)
        k = np.nonzero(hit)[0]
        idx.append(k)
        dx.append(np.full(len(k), ox))
        dy.append(np.full(len(k), oy))
    return np.concatenate(idx), np.concatenate(dx), np.concatenate(dy)


def periodic_segments(ax_, ay_, bx, by, lx, ly, tilt=0.0):
    """Each contact from (ax, ay) along (bx, by), cut into the pieces that lie
    in the cell: the segment shifted back by every cell tile it passes through
    (the clip path then cuts it at the edge). Returns (segments, contact index
    of each, number of edge crossings). A sheared cell: every translate of the
    segment by its lattice whose bounding box meets the window (the clip path
    keeps what lies inside)."""
    if tilt != 0.0:
        ex, ey = ax_ + bx, ay_ + by
        pieces = [np.arange(len(ax_))]
        sx_, sy_ = [np.zeros(len(ax_))], [np.zeros(len(ax_))]
        lo_x, hi_x = np.minimum(ax_, ex), np.maximum(ax_, ex)
        lo_y, hi_y = np.minimum(ay_, ey), np.maximum(ay_, ey)
        for ox, oy in lattice_shifts(lx, ly, tilt):
            k = np.nonzero((lo_x + ox < lx) & (hi_x + ox > 0.0) & (lo_y + oy < ly) & (hi_y + oy > 0.0))[0]
            pieces.append(k)
            sx_.append(np.full(len(k), -ox))
            sy_.append(np.full(len(k), -oy))
        idx = np.concatenate(pieces)
        sx, sy = np.concatenate(sx_), np.concatenate(sy_)
        seg = np.stack([np.stack([ax_[idx] - sx, ay_[idx] - sy], -1),
                        np.stack([ex[idx] - sx, ey[idx] - sy], -1)], 1)
        return seg, idx, len(idx) - len(ax_)
    ex, ey = ax_ + bx, ay_ + by
    kx, ky = np.floor(ex / lx), np.floor(ey / ly)  # tile of the far end: -1, 0 or 1
    pieces = [(np.arange(len(ax_)), np.zeros(len(ax_)), np.zeros(len(ax_)))]
    far = np.nonzero((kx != 0) | (ky != 0))[0]
    pieces.append((far, kx[far], ky[far]))
    # Across a corner: the middle piece lies in a third tile, (kx, 0) if the
    # segment crosses its x edge first, else (0, ky).
    both = far[(kx[far] != 0) & (ky[far] != 0)]
    if len(both):
        edge_x = np.where(kx[both] > 0, lx, 0.0)
        edge_y = np.where(ky[both] > 0, ly, 0.0)
        tx = (edge_x - ax_[both]) / bx[both]
        ty = (edge_y - ay_[both]) / by[both]
        first_x = tx < ty
        pieces.append((both, np.where(first_x, kx[both], 0.0), np.where(first_x, 0.0, ky[both])))
    idx = np.concatenate([p[0] for p in pieces])
    sx = np.concatenate([p[1] for p in pieces]) * lx
    sy = np.concatenate([p[2] for p in pieces]) * ly
    seg = np.stack([np.stack([ax_[idx] - sx, ay_[idx] - sy], -1),
                    np.stack([ex[idx] - sx, ey[idx] - sy], -1)], 1)
    return seg, idx, len(idx) - len(ax_)


def layout(size, width, height, colorbar):
    """Figure size in pixels and the axes rectangle (figure fractions) that
    holds the box width x height at its aspect ratio."""
    margin, caption, bar = 12, 52, (110 if colorbar else 0)
    if size and "x" in size:
        w, h = (int(v) for v in size.split("x"))
    else:
        w = int(size) if size else 1000
        aw = w - 2 * margin - bar
        h = int(round(aw * height / width)) + 2 * margin + caption
    aw, ah = w - 2 * margin - bar, h - 2 * margin - caption
    scale = min(aw / width, ah / height)  # pixels per unit length
    pw, ph = width * scale, height * scale
    x0 = margin + (aw - pw) / 2
    y0 = caption + margin + (ah - ph) / 2
    return (w, h), (x0 / w, y0 / h, pw / w, ph / h), scale


def caption_text(d):
    def num(v, fmt):
        return "–" if v is None or not np.isfinite(v) else format(v, fmt)
    parts = [f"n = {int(d['n'])}", f"Φ = {num(d['phi'], '.4f')}", f"z = {num(d['z'], '.3f')}",
             f"x₀ = {num(d['x0'], '.3f')}", f"q = {num(d['q'], '.4f')}",
             f"ε₂ = {num(d['eps2'], '.5f')}"]
    head = d.get("source", "")
    if d.get("label"):
        head += f" ({d['label']})"
    return head, "    ".join(parts)


def render(data, out, color_by, contacts, size):
    ext = os.path.splitext(out)[1].lower().lstrip(".")
    if ext not in ("png", "svg", "pdf"):
        raise SystemExit(f"render.py: {out}: the picture must end in .png, .svg or .pdf")
    fig, summary = draw(read(data), color_by, contacts, size)
    meta = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[ext]
    tmp = f"{out}.tmp-{os.getpid()}"
    try:
        fig.savefig(tmp, format=ext, dpi=DPI, metadata=meta)
        os.replace(tmp, out)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"{out}: {summary}")


def draw(d, color_by="force", contacts=True, size=""):
    """The picture of render data d (a dict: the render data file's datasets
    and attributes) as a matplotlib figure, and its summary line."""
    periodic = int(d["periodic"]) == 1
    tilt = float(d.get("tilt", 0.0))  # a sheared cell (files before it: a rectangle)
    bx0, bx1, by0, by1 = (float(d[k]) for k in ("box_x0", "box_x1", "box_y0", "box_y1"))
    width, height = bx1 - bx0, by1 - by0
    x, y, r = d["x"], d["y"], d["radius"]
    rattler = d["rattler"].astype(bool)
    colorbar = color_by != "none"
    (w, h), rect, scale = layout(size, width, height, colorbar)
    fig = plt.figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    ax = fig.add_axes(rect)
    ax.set_xlim(bx0, bx1)
    ax.set_ylim(by0, by1)
    ax.set_aspect("equal")
    ax.set_axis_off()
    clip = Rectangle((bx0, by0), width, height, transform=ax.transData, fill=False, lw=0)
    ax.add_patch(clip)

    # Disks (with their periodic images), as one collection.
    if periodic:
        gi, ox, oy = tiles_of_disks(x, y, r, width, height, tilt)
    else:
        gi, ox, oy = np.arange(len(x)), np.zeros(len(x)), np.zeros(len(x))
    mappable = None
    if color_by in ("rotation", "velocity"):
        values = d["theta"] if color_by == "rotation" else d["speed"]
        # The scale ends at the 98th percentile of the non-rattlers (a few
        # rattlers spin or move far more than the network); beyond, the end colour.
        ref = np.abs(values[~rattler]) if np.any(~rattler) else np.abs(values)
        lim = max(float(np.percentile(ref, 98)) if len(ref) else 0.0, 1e-12)
        if color_by == "rotation":
            norm, cmap, label = Normalize(-lim, lim, clip=True), "coolwarm", r"rotation angle $\theta$ (rad)"
        else:
            norm, cmap, label = Normalize(0.0, lim, clip=True), "viridis", r"speed $|u|$ ($a/\tau$)"
        colors = plt.get_cmap(cmap)(norm(values))
        mappable = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    else:
        colors = np.tile(matplotlib.colors.to_rgba(GRAIN), (len(x), 1))
    colors[rattler] = matplotlib.colors.to_rgba(RATTLER)
    disks = EllipseCollection(2 * r[gi], 2 * r[gi], np.zeros(len(gi)), units="xy",
                              offsets=np.column_stack([x[gi] + ox, y[gi] + oy]),
                              offset_transform=ax.transData, facecolors=colors[gi],
                              edgecolors="#9a9a9a", linewidths=0.15 if len(x) > 20000 else 0.3)
    disks.set_clip_path(clip)
    ax.add_collection(disks)

    # Contacts: width proportional to the normal force, the largest widest.
    segments, crossings, sliding = 0, 0, 0
    ci, fn = d["contact_i"].astype(int), d["contact_fn"]
    slide = d["contact_sliding"].astype(bool)
    nwall = len(d["wall_grain"])
    if contacts and (len(ci) or nwall):
        if periodic:
            seg, idx, crossings = periodic_segments(x[ci], y[ci], d["contact_bx"], d["contact_by"],
                                                    width, height, tilt)
        else:
            seg = np.stack([np.column_stack([x[ci], y[ci]]),
                            np.column_stack([x[ci] + d["contact_bx"], y[ci] + d["contact_by"]])], 1)
            idx = np.arange(len(ci))
        f, sl = fn[idx], slide[idx]
        if nwall:  # grain-wall contacts: centre to the contact point on the wall
            wg = d["wall_grain"].astype(int)
            wseg = np.stack([np.column_stack([x[wg], y[wg]]),
                             np.column_stack([d["wall_x"], d["wall_y"]])], 1)
            seg = np.concatenate([seg, wseg]) if len(seg) else wseg
            f = np.concatenate([f, d["wall_fn"]])
            sl = np.concatenate([sl, d["wall_sliding"].astype(bool)])
        fmax = float(np.max(f)) if len(f) and np.max(f) > 0 else 1.0
        mean_d = 2.0 * float(np.mean(r))
        wmax = 0.4 * mean_d * scale * 72.0 / DPI  # points: about half a mean diameter
        if color_by == "force":
            norm = Normalize(0.0, fmax)
            cmap = matplotlib.colors.LinearSegmentedColormap.from_list(
                "force", plt.get_cmap(FORCE_CMAP)(np.linspace(0.08, 0.95, 256)))
            lc = plt.get_cmap(cmap)(norm(f))
            mappable = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
            label = r"normal force $F_N$ ($aP$)"
        else:
            lc = np.tile(matplotlib.colors.to_rgba(CONTACT), (len(f), 1))
        lc[sl] = matplotlib.colors.to_rgba(SLIDING)
        lines = LineCollection(seg, linewidths=wmax * f / fmax, colors=lc, capstyle="round")
        lines.set_clip_path(clip)
        ax.add_collection(lines)
        segments = len(seg)
        sliding = int(np.count_nonzero(slide)) + int(np.count_nonzero(d["wall_sliding"]))

    # The cell's edges, or the walls.
    ax.add_patch(Rectangle((bx0, by0), width, height, fill=False,
                           lw=0.8 if periodic else 3.0, ls="--" if periodic else "-",
                           edgecolor="#555555" if periodic else "#303030", clip_on=False))

    # Colour bar, legend, caption.
    if mappable is not None:
        cax = fig.add_axes((1 - 95 / w, rect[1] + 0.1 * rect[3], 16 / w, 0.8 * rect[3]))
        extend = {"rotation": "both", "velocity": "max"}.get(color_by, "neither")
        fig.colorbar(mappable, cax=cax, extend=extend).set_label(label, fontsize=9)
        cax.tick_params(labelsize=8)
    handles = [Patch(facecolor=RATTLER, edgecolor="#9a9a9a", lw=0.5, label="rattler")]
    if contacts:
        handles.insert(0, Line2D([], [], color=SLIDING, lw=2, label="sliding contact"))
    fig.legend(handles=handles, loc="lower right", fontsize=8, frameon=False, ncol=len(handles),
               bbox_to_anchor=(1 - 8 / w, 22 / h), borderaxespad=0.0, handlelength=1.5)
    head, body = caption_text(d)
    fig.text(12 / w, 30 / h, head, fontsize=8, color="#555555", va="bottom")
    fig.text(12 / w, 10 / h, body, fontsize=9, va="bottom")

    summary = (f"{len(x)} disks ({len(gi) - len(x)} images at the edges), {len(ci)} contacts"
               f"{f' and {nwall} with walls' if nwall else ''}, {segments} segments"
               f" ({crossings} across the edges), {sliding} sliding, {int(np.count_nonzero(rattler))}"
               f" rattlers, {w}x{h} px")
    return fig, summary


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--color-by", default="force", choices=["force", "rotation", "velocity", "none"])
    p.add_argument("--no-contacts", action="store_true")
    p.add_argument("--size", default="")
    p.add_argument("pairs", nargs="+", help="DATA.h5 PICTURE ...")
    a = p.parse_args(argv)
    if len(a.pairs) % 2:
        p.error("give DATA.h5 PICTURE pairs")
    for k in range(0, len(a.pairs), 2):
        render(a.pairs[k], a.pairs[k + 1], a.color_by, not a.no_contacts, a.size)


if __name__ == "__main__":
    main(sys.argv[1:])
