"""The detection half of the method in one call: metric, H-shock, metric
coarsening, anisotropy, classes and layers.

>>> a = analyse(mesh, cf=2.0)                     # doctest: +SKIP
>>> a.metric.shape, a.n_layers, a.anisotropic.sum()  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import metric
from ..model.errors import ParameterError
from .layering import DEFAULT_ANISO_THRESHOLD, aniso_classes, layer_points


@dataclass(frozen=True, eq=False)
class Analysis:
    """Point metric, sizes, anisotropy and layers of a mesh (N points, d = 2
    for planar 2D, 3 for 3D and surfaces). All arrays float64 / int64 / bool.

    metric : (N, d, d) point metric after the eigenvalue correction and H-shock.
    coarse_metric : (N, d, d) after metric coarsening with ``cf``.
    sizes : (N, d) ascending sizes of ``metric``; directions : (N, d, d) columns.
    h_min, h_max : (N,).
    anisotropic : (N,) bool, ``h_max / h_min > aniso_threshold``.
    aniso_class : (N,) int 1..n_classes; class_edges : (n_classes + 1,) bin edges
        of h_max/h_min (see :func:`metriccoarsen.volume.layering.aniso_classes`).
    layer : (N,) int, 1 at the wall (or wake centreline), -1 none.
    n_layers : boundary-layer layers at the wall; seeds : (S,) wall seeds.
    wake_layer : (N,) bool, points layered by the wake pass; wake_seeds : (W,).
    hshock_changed : number of points whose metric H-shock changed.
    cell_metric : (n_cells, d, d) cell metric.
    cf, hshock, aniso_threshold, n_classes : the parameters used.
    """

    metric: np.ndarray
    coarse_metric: np.ndarray
    sizes: np.ndarray
    directions: np.ndarray
    h_min: np.ndarray
    h_max: np.ndarray
    anisotropic: np.ndarray
    aniso_class: np.ndarray
    class_edges: np.ndarray
    layer: np.ndarray
    n_layers: int
    seeds: np.ndarray
    wake_layer: np.ndarray
    wake_seeds: np.ndarray
    hshock_changed: int
    cell_metric: np.ndarray
    cf: float
    hshock: float | None
    aniso_threshold: float
    n_classes: int

    @property
    def ratio(self) -> np.ndarray:
        """(N,) stretching ratio h_max / h_min."""
        return self.h_max / self.h_min

    def class_counts(self) -> dict:
        """``{'C1': n1, ...}`` points per anisotropy class (paper Table 2, first row)."""
        cnt = np.bincount(self.aniso_class, minlength=self.n_classes + 1)[1:]
        return {f"C{k + 1}": int(v) for k, v in enumerate(cnt)}

    def summary(self) -> dict:
        return {
            "points": int(len(self.h_min)),
            "anisotropic_points": int(self.anisotropic.sum()),
            "layers": int(self.n_layers),
            "layered_points": int((self.layer > 0).sum()),
            "wake_points": int(self.wake_layer.sum()),
            "seeds": int(len(self.seeds)),
            "hshock_changed": int(self.hshock_changed),
            "classes": self.class_counts(),
        }


def _num(name, v, *, gt):
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {v!r}") from None
    if not np.isfinite(x) or not x > gt:
        raise ParameterError(f"{name} must be > {gt:g}, got {v!r}")
    return x


def _metric_sizes(mesh, hshock, hshock_sweeps, cells=True):
    """Point metric after H-shock with its sizes and directions:
    (M (N, d, d), cell metric (n_cells, d, d), h (N, d) ascending sizes,
    V (N, d, d) directions as columns, changed (N,) bool).

    In 3D the decomposition is not recomputed: H-shock scales each point's
    whole tensor, so its sizes are the point metric's divided by
    ``sqrt(scale)`` along the same eigenvectors (equal to an eigen-solve of
    the corrected metric to rounding; directions up to sign and within equal
    sizes). 2D keeps the closed-form eigen-solve of the corrected metric.
    """
    if metric.metric_dim(mesh) == 3:
        M, cellM, hp, U = metric._point_metric_parts(mesh, cells=cells)
        scale, changed = metric._hshock_scale(mesh, M, beta=hshock, max_sweeps=hshock_sweeps)
        if scale is None:
            return M, cellM, hp, U, changed
        h = hp / np.sqrt(scale)[:, None]
        return M * scale[:, None, None], cellM, h, U, changed
    M, cellM = metric.point_metric(mesh, return_cell_metric=True) if cells else (metric.point_metric(mesh), None)
    M, changed = metric.hshock(mesh, M, beta=hshock, max_sweeps=hshock_sweeps)
    h, V = metric.sizes_directions(M)
    return M, cellM, h, V, changed


def analyse(mesh, *, cf: float = 2.0, hshock: float | None = metric.DEFAULT_HSHOCK, aniso_threshold: float | None = None,
            n_classes: int = 3, class_edges=None, walls=None, wake: bool = True,
            cos_threshold: float = 0.8, hshock_sweeps: int = 100) -> Analysis:
    """Analyse a mesh: point metric (with eigenvalue correction), H-shock,
    metric coarsening, anisotropy, classes and boundary-layer / wake layers.

    Parameters
    ----------
    mesh : HybridMesh (N points; d = 2 planar, 3 volume or surface).
    cf : metric coarsening factor C_cf > 0 (default 2; < 1 would refine).
    hshock : H-shock bound beta_shock > 1, default 2.0 (``None`` = off).
    aniso_threshold : h_max/h_min above which a point is anisotropic, > 1
        (``None`` = default 4).
    n_classes : number of anisotropy classes >= 1 (default 3).
    class_edges : optional bin edges from a finer level (same scale).
    walls : optional boundary zone names used as walls (default: detected).
    wake : layer the wake (steps 6-8).
    cos_threshold : metric-space alignment bound of the layering sweep.
    hshock_sweeps : most H-shock sweeps.

    The options are keyword-only and validated: a bad value raises
    ParameterError naming the parameter.

    Returns
    -------
    Analysis
        The (N, d, d) metrics, (N, d) sizes, (N,) classes and layers (see
        :class:`Analysis`).
    """
    cf = metric._check_cf(cf)
    if hshock is not None:
        hshock = _num("hshock", hshock, gt=1)
    thr = DEFAULT_ANISO_THRESHOLD if aniso_threshold is None else _num("aniso_threshold", aniso_threshold, gt=1)
    if isinstance(n_classes, bool) or not isinstance(n_classes, (int, np.integer)) or n_classes < 1:
        raise ParameterError(f"n_classes must be an integer >= 1, got {n_classes!r}")
    M, cellM, h, V, changed = _metric_sizes(mesh, hshock, hshock_sweeps)
    coarse = metric.from_sizes(metric.coarsen_sizes(h, cf), V)
    hmin, hmax = h[:, 0].copy(), h[:, -1].copy()
    ratio = hmax / hmin
    aniso = ratio > thr
    cls, edges = aniso_classes(ratio, threshold=thr, n_classes=int(n_classes), edges=class_edges)
    lay = layer_points(mesh, h, V, aniso, walls=walls, wake=wake, cos_threshold=cos_threshold)
    return Analysis(
        metric=M, coarse_metric=coarse, sizes=h, directions=V, h_min=hmin, h_max=hmax,
        anisotropic=aniso, aniso_class=cls, class_edges=edges, layer=lay.layer, n_layers=lay.n_layers,
        seeds=lay.seeds, wake_layer=lay.wake_layer, wake_seeds=lay.wake_seeds,
        hshock_changed=int(changed.sum()), cell_metric=cellM, cf=cf, hshock=hshock,
        aniso_threshold=thr, n_classes=int(n_classes),
    )


def point_classes(mesh, *, hshock: float | None = metric.DEFAULT_HSHOCK, aniso_threshold: float | None = None,
                  n_classes: int = 3, class_edges=None, hshock_sweeps: int = 100):
    """Only the anisotropy classes of :func:`analyse` (same parameters, same
    values): point metric, H-shock, sizes, classes; no layering, no coarsened
    metric. For a mesh whose classes are all that is needed (the coarse mesh of
    the last level, for its report's classes table).

    Parameters
    ----------
    mesh : HybridMesh (N points).
    hshock, aniso_threshold, n_classes, class_edges, hshock_sweeps : as in
        :func:`analyse`.

    Returns
    -------
    cls : (N,) int64 in 1..n_classes, ``analyse(...).aniso_class``.
    edges : (n_classes + 1,) float64, ``analyse(...).class_edges``.
    """
    if hshock is not None:
        hshock = _num("hshock", hshock, gt=1)
    thr = DEFAULT_ANISO_THRESHOLD if aniso_threshold is None else _num("aniso_threshold", aniso_threshold, gt=1)
    if isinstance(n_classes, bool) or not isinstance(n_classes, (int, np.integer)) or n_classes < 1:
        raise ParameterError(f"n_classes must be an integer >= 1, got {n_classes!r}")
    _, _, h, _, _ = _metric_sizes(mesh, hshock, hshock_sweeps, cells=False)  # no cell metric needed
    return aniso_classes(h[:, -1] / h[:, 0], threshold=thr, n_classes=int(n_classes), edges=class_edges)
