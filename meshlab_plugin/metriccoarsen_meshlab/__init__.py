"""A PyMeshLab filter for metriccoarsen's surface coarsening.

MeshLab's GUI loads compiled C++ plugins only (``MeshSet.load_plugin`` too), so
this filter is a plain Python function for PyMeshLab scripts::

    import pymeshlab
    from metriccoarsen_meshlab import meshing_decimation_metric_coarsening

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh("bunny.off")
    stats = meshing_decimation_metric_coarsening(ms, targetperc=0.1)
    ms.save_current_mesh("bunny_coarse.ply")

Names follow PyMeshLab: category first, lower-case run-together parameters,
``targetperc`` = fraction of faces KEPT, lengths as ``PercentageValue`` (percent of
the bounding-box diagonal) or ``PureValue`` (absolute).
"""

from __future__ import annotations

from .filter import MetricCoarseningParameterError, meshing_decimation_metric_coarsening

__all__ = ["meshing_decimation_metric_coarsening", "MetricCoarseningParameterError"]
