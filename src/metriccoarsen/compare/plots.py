"""PNG plots of a comparison (matplotlib, Agg backend)."""

from __future__ import annotations

import numpy as np

from . import measures

__all__ = ["plot_error_curves", "plot_renders", "render_axes"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_error_curves(rows, path: str) -> str:
    """Hausdorff max / mean (relative) and min angle against output faces, one
    line per tool (log-log for the errors)."""
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
    tools = list(dict.fromkeys(r["tool"] for r in rows if r["tool"] != "identity"))
    for t in tools:
        rs = sorted((r for r in rows if r["tool"] == t), key=lambda r: r["faces"])
        x = [r["faces"] for r in rs]
        for ax, key in zip(axs, ("hausdorff_max", "hausdorff_mean", "min_angle_deg")):
            y = [max(r[key], 1e-12) if key != "min_angle_deg" else r[key] for r in rs]
            ax.plot(x, y, "o-", label=t)
    for ax, key in zip(axs, ("hausdorff_max", "hausdorff_mean", "min_angle_deg")):
        ax.set_xscale("log")
        if key != "min_angle_deg":
            ax.set_yscale("log")
        ax.set_xlabel("output faces")
        ax.set_ylabel(key + (" / bbox diagonal" if key.startswith("hausdorff") else ""))
        ax.grid(True, which="both", alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _view(elev=25.0, azim=-60.0):
    e, a = np.radians(elev), np.radians(azim)
    d = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])  # towards the viewer
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(up, d)
    x /= np.linalg.norm(x)
    y = np.cross(d, x)
    return x, y, d


def render_axes(ax, points, faces, *, view=None, light=None, edges=True):
    """Flat-shaded orthographic render of a surface on a matplotlib Axes:
    painter's order (far faces first), Lambert shading |n . l| (triangles grey-blue,
    quads orange-ish)."""
    from matplotlib.collections import PolyCollection

    x, y, d = view or _view()
    lt = np.asarray(light if light is not None else 0.6 * d + 0.3 * y + 0.2 * x)
    lt = lt / np.linalg.norm(lt)
    P = np.asarray(points, np.float64)
    f = measures._faces(faces)
    verts, depth, cols = [], [], []
    base = {"triangle": np.array([0.55, 0.65, 0.85]), "quad": np.array([0.95, 0.65, 0.35])}
    for kind, poly in f.items():
        if not len(poly):
            continue
        p = P[poly]
        n = measures.face_normals(P, {kind: poly})
        shade = 0.25 + 0.75 * np.abs(n @ lt)
        verts.append(np.stack([p @ x, p @ y], axis=2))
        depth.append((p @ d).mean(axis=1))
        cols.append(shade[:, None] * base[kind][None])
    depth = np.concatenate(depth)
    order = np.argsort(depth, kind="stable")
    allv = [v for vs in verts for v in vs]
    allc = np.concatenate(cols)
    pc = PolyCollection([allv[i] for i in order], facecolors=allc[order],
                        edgecolors=(0, 0, 0, 0.35) if edges else "face", linewidths=0.15 if edges else 0)
    ax.add_collection(pc)
    xy = np.stack([P @ x, P @ y], axis=1)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.03 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.axis("off")


def plot_renders(points, faces, outputs: dict, rows, ratio: float, path: str) -> str:
    """Side-by-side renders: the input, then each tool's output at ``ratio``."""
    plt = _plt()
    panels = [("input", points, faces, None)]
    for r in rows:
        if r["ratio"] == ratio and r["tool"] != "identity":
            Po, Fo = outputs[(r["tool"], ratio)]
            panels.append((r["tool"], Po, Fo, r))
    n = len(panels)
    cols = min(n, 4)
    nrows = int(np.ceil(n / cols))
    fig, axs = plt.subplots(nrows, cols, figsize=(4.2 * cols, 4.2 * nrows), squeeze=False)
    for ax in axs.ravel():
        ax.axis("off")
    for ax, (name, P, F, r) in zip(axs.ravel(), panels):
        nf = sum(len(v) for v in measures._faces(F).values())
        render_axes(ax, P, F, edges=nf < 40000)
        title = f"{name}: {nf} faces"
        if r is not None:
            title += f"\nH max {r['hausdorff_max']:.2e}, min angle {r['min_angle_deg']:.1f}"
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"faces kept: {ratio:g}", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
