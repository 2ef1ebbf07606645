"""Small analytic test meshes shared by the test modules (not a test module)."""

import numpy as np


def icosphere(level=4):
    """Unit icosphere: 20 * 4**level triangles; returns (P (N, 3), F (T, 3))."""
    t = (1 + 5**0.5) / 2
    P = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(level):
        e = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        key = e[:, 0] * 10**7 + e[:, 1]
        u, inv = np.unique(key, return_inverse=True)
        mid = 0.5 * (P[u // 10**7] + P[u % 10**7])
        m = inv.reshape(-1, 3) + len(P)
        P = np.concatenate([P, mid])
        a, b, c = F.T
        ab, bc, ca = m.T
        F = np.concatenate([np.stack(x, 1) for x in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return P / np.linalg.norm(P, axis=1, keepdims=True), F
