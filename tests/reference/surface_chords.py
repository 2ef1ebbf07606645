"""Reference forms of :mod:`metriccoarsen.surface.chords` for the tests (not used by the package)."""

from __future__ import annotations

import numpy as np

from metriccoarsen.surface.chords import _quadrics_area
from metriccoarsen.surface.coarsen import _CI, _CJ


def quadrics(points, quads, tris, fa=None, fb=None, fface_normal=None):
    """Garland-Heckbert quadrics (n, 4, 4) float64 of the quad engine: the compact
    rows (10, n) of ``chords._quadrics_area`` expanded into symmetric matrices."""
    C = _quadrics_area(points, quads, tris, fa, fb, fface_normal)[0]
    Q = np.empty((C.shape[1], 4, 4))
    for r, (i, j) in enumerate(zip(_CI, _CJ)):
        Q[:, i, j] = C[r]
        Q[:, j, i] = C[r]
    return Q
