"""The paper's pipeline for volume meshes (2D and 3D hybrid), one module per step.

In pipeline order:

* :mod:`.metric`       cell metric, point metric, eigenvalue correction, H-shock, metric coarsening
* :mod:`.layering`     anisotropy classes, boundary-layer and wake layering (Table 1's steps)
* :mod:`.analysis`     the whole analysis of one mesh (metric + classes + layers)
* :mod:`.selection`    removable edges: layer chords, spacing criterion, independent sets
* :mod:`.sheets`       sheets and chords of structured blocks, collapsed whole
* :mod:`.collapse`     batched edge contraction with validity checks
* :mod:`.transitions`  per-type transition tables (quad -> triangle, hexahedron -> wedge, ...)
* :mod:`.smoothing`    metric-weighted Laplacian smoothing of the free points
* :mod:`.hierarchy`    levels, parent maps, ``coarsen``
* :mod:`.report`       ``info`` / report dictionaries

Beside them: :mod:`.default_mesh` (the built-in NACA0012 hybrid mesh) and
:mod:`.plotting` (fine-over-coarse PNGs). Compiled code sits beside the module
it serves and is named after it (``_metric_jit`` for ``metric``, ...).
"""
