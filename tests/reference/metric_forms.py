"""Reference forms of the metric kernels for the tests (not used by the package)."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=False)
def edge_quadratic_forms(M, P, Q, v):  # pragma: no cover - compiled
    """``v^T M_P v`` and ``v^T M_Q v`` per edge from the d(d+1)/2 components:
    M (N, d, d), P, Q (E,) int64, v (E, d) unit directions -> qP, qQ (E,).

    Same order as ``metric.hshock``'s component loop: for i <= j,
    ``w = v_i v_j (1 if i == j else 2)``, ``q += M_ij w``.
    """
    ne = P.shape[0]
    d = v.shape[1]
    qP = np.empty(ne)
    qQ = np.empty(ne)
    for e in range(ne):
        p = P[e]
        q = Q[e]
        ap = 0.0
        aq = 0.0
        for i in range(d):
            for j in range(i, d):
                f = 1.0 if i == j else 2.0
                w = v[e, i] * v[e, j] * f
                ap += M[p, i, j] * w
                aq += M[q, i, j] * w
        qP[e] = ap
        qQ[e] = aq
    return qP, qQ
