"""PNG plots (matplotlib, Agg): fine mesh in red under the coarse mesh in green,
as in the paper's figures."""

from __future__ import annotations

import numpy as np

from ..model import topology as T
from ..model.atomic import atomic_path


def _edges_2d(mesh):
    """(E, 2, 2) segment coordinates to draw: all edges (2D) or the boundary
    facets' edges projected on x, y (3D)."""
    if mesh.dim == 2:
        e = T.edges(mesh)
    else:
        parts = []
        for f in T.boundary_faces(mesh).values():
            k = f.shape[1]
            loc = np.c_[np.arange(k), np.roll(np.arange(k), -1)]
            parts.append(np.sort(f[:, loc].reshape(-1, 2), axis=1))
        e = np.unique(np.concatenate(parts), axis=0) if parts else np.zeros((0, 2), int)
    return mesh.points[e][:, :, :2]


def plot_overlay(fine, coarse, path, *, windows=None, title=None, dpi=110):
    """Write a PNG of ``fine`` (red) under ``coarse`` (green).

    windows : list of (xmin, xmax, ymin, ymax) views, one panel each; default:
    the whole mesh plus, for meshes with a boundary layer, a zoom on the
    smallest boundary zone (e.g. the airfoil).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    segf = _edges_2d(fine)
    segc = _edges_2d(coarse)
    if windows is None:
        lo, hi = fine.points[:, :2].min(0), fine.points[:, :2].max(0)
        windows = [(lo[0], hi[0], lo[1], hi[1])]
        z = _smallest_zone_box(fine)
        if z is not None:
            windows.append(z)
    fig, axes = plt.subplots(1, len(windows), figsize=(7 * len(windows), 6), squeeze=False)
    for ax, (x0, x1, y0, y1) in zip(axes[0], windows):
        ax.add_collection(LineCollection(segf, colors="red", linewidths=0.3, alpha=0.8))
        ax.add_collection(LineCollection(segc, colors="green", linewidths=0.5))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)


def _smallest_zone_box(mesh):
    best = None
    for b, z in zip(mesh.facets, mesh.facet_zone):
        for zid in np.unique(z):
            p = mesh.points[b.data[z == zid].ravel()][:, :2]
            ext = float(np.ptp(p, axis=0).max())
            if best is None or ext < best[0]:
                best = (ext, p.min(0), p.max(0))
    if best is None:
        return None
    ext, lo, hi = best
    full = float(np.ptp(mesh.points[:, :2], axis=0).max())
    if ext > 0.5 * full:
        return None
    c = 0.5 * (lo + hi)
    r = 0.6 * ext
    return (c[0] - r, c[0] + r, c[1] - 0.6 * r, c[1] + 0.6 * r)
