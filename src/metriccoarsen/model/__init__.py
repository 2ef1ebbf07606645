"""The mesh model and what every stage reads.

Modules, from the data to the measures:

* :mod:`.errors`    the exception hierarchy (``MetricCoarsenError`` and its ``ValueError`` subclasses)
* :mod:`.cells`     cell types: node counts, local edges and faces, VTK orders
* :mod:`.mesh`      ``HybridMesh``: points, homogeneous cell blocks, tagged facets, named zones
* :mod:`.topology`  edges, faces, boundary facets and adjacency built from the cell blocks;
                    ``nonconforming_faces`` (conformity check), ``facet_keys``
* :mod:`.geometry`  signed measures, scaled Jacobians, ``aspect_ratio``, ``min_angle_deg``,
                    mirrored cells, the quality summary
* :mod:`.atomic`    atomic file writes (temporary file, then rename)

Compiled code sits beside the module it serves: ``_mesh_jit`` (``mesh``),
``_topology_jit`` (``topology``), ``_geometry_jit`` (``geometry``); the
kernels several modules share (union-find, small sorts, triangle measures,
metric edge length) and the one set of
numba options are in ``_shared_jit``.
"""
