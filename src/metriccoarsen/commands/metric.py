"""``metriccoarsen metric MESH OUT.vtu [--plot P.png] [--cf C] [--hshock B] [--aniso-threshold T]``

Writes the point metric, sizes, anisotropy and layers as VTU point data (names
fixed by the contract): ``metric`` (N, 9) the 3x3 tensor row by row (2D pads
with zeros and a 1 on the z diagonal), ``h_min``, ``h_max``, ``anisotropic``
(0/1), ``aniso_class``, ``layer``. Written with meshio directly (the mesh cells
as meshio cell blocks), atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import numpy as np

from ..model.atomic import atomic_path
from ..model.errors import ParameterError

NAME = "metric"
HELP = "write the point metric, sizes, anisotropy and layers as VTU"


def add_arguments(p) -> None:
    p.add_argument("mesh")
    p.add_argument("output")
    p.add_argument("--plot", default=None)
    p.add_argument("--cf", type=float, default=2.0)
    p.add_argument("--hshock", type=float, default=None)
    p.add_argument("--aniso-threshold", type=float, default=None)


def point_data(a) -> dict:
    """The VTU point-data arrays of an :class:`~metriccoarsen.volume.analysis.Analysis`."""
    M = a.metric
    n, d = M.shape[0], M.shape[1]
    full = np.zeros((n, 3, 3))
    full[:, :d, :d] = M
    if d == 2:
        full[:, 2, 2] = 1.0
    return {
        "metric": full.reshape(n, 9),
        "h_min": a.h_min.astype(np.float64),
        "h_max": a.h_max.astype(np.float64),
        "anisotropic": a.anisotropic.astype(np.int32),
        "aniso_class": a.aniso_class.astype(np.int32),
        "layer": a.layer.astype(np.int32),
    }


def write_vtu(mesh, a, path: str) -> None:
    """Write mesh + analysis point data to ``path`` (.vtu) atomically."""
    import meshio

    pts = mesh.points
    if pts.shape[1] == 2:
        pts = np.c_[pts, np.zeros(len(pts))]
    cells = [(b.type, np.asarray(b.data)) for b in mesh.cells if len(b)]
    out = meshio.Mesh(pts, cells, point_data=point_data(a))
    with atomic_path(path) as tmp:
        out.write(tmp, file_format="vtu")


def plot(mesh, a, path: str, *, max_ellipses: int = 30000) -> None:
    """PNG of the metric ellipses (semi-axes h_min, h_max, the unit ball of the
    metric) over the mesh edges, coloured by layer (grey: unlayered). 3D meshes
    are shown projected on the xy plane. At most ``max_ellipses`` ellipses
    (every k-th point beyond that)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection

    from ..model.topology import edges

    pts = mesh.points[:, :2]
    E = edges(mesh)
    fig, ax = plt.subplots(figsize=(10, 8), dpi=120)
    ax.add_collection(LineCollection(pts[E], colors="0.75", linewidths=0.2))
    n = len(pts)
    step = max(1, -(-n // max_ellipses))
    sel = np.arange(0, n, step)
    V = a.directions[sel]
    vmax = V[:, :2, -1]
    ang = np.degrees(np.arctan2(vmax[:, 1], vmax[:, 0]))
    lay = a.layer[sel]
    cmap = plt.get_cmap("viridis")
    top = max(int(a.layer.max()), 1)
    col = np.where(lay[:, None] > 0, cmap(np.clip(lay, 1, top) / top), (0.55, 0.55, 0.55, 0.6))
    ec = EllipseCollection(2 * a.h_max[sel], 2 * a.h_min[sel], ang, units="xy", offsets=pts[sel],
                           offset_transform=ax.transData, facecolors="none", edgecolors=col, linewidths=0.4)
    ax.add_collection(ec)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(f"metric ellipses: {int(a.anisotropic.sum())} anisotropic points, "
                 f"{a.n_layers} layers, {int(a.wake_layer.sum())} wake points")
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def run(args) -> int:
    from .. import io
    from ..volume.analysis import analyse

    if not str(args.output).lower().endswith(".vtu"):
        raise ParameterError(f"OUTPUT must be a .vtu file, got {args.output!r}")
    if args.plot is not None and not str(args.plot).lower().endswith(".png"):
        raise ParameterError(f"--plot must be a .png file, got {args.plot!r}")
    # validate options before reading the mesh
    if not (args.cf > 0):
        raise ParameterError(f"--cf must be > 0, got {args.cf}")
    if args.hshock is not None and not (args.hshock > 1):
        raise ParameterError(f"--hshock must be > 1, got {args.hshock}")
    if args.aniso_threshold is not None and not (args.aniso_threshold > 1):
        raise ParameterError(f"--aniso-threshold must be > 1, got {args.aniso_threshold}")
    mesh = io.read(args.mesh)
    kw = {"cf": args.cf, "aniso_threshold": args.aniso_threshold}
    if args.hshock is not None:
        kw["hshock"] = args.hshock
    a = analyse(mesh, **kw)
    write_vtu(mesh, a, args.output)
    if args.plot:
        plot(mesh, a, args.plot)
    return 0
