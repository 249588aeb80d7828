"""Small 3-vector arithmetic written out (for the per-step hot paths).

``np.cross`` costs 15-25 us a call on 3-vectors (its axis handling and broadcasting set-up
dominate); the same products written out cost about 1 us and round the same way: each
component is ``a_i b_j - a_j b_i`` with the two products rounded and then subtracted, as
``np.cross`` computes it, so the results are bit-identical.
"""

from __future__ import annotations

import numpy as np


def cross(a, b) -> np.ndarray:
    """``a x b`` for two 3-vectors (sequences or arrays of shape (3,)), as a (3,) array."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cross_rows(w, rs: np.ndarray) -> np.ndarray:
    """``w x r`` for one 3-vector ``w`` and each row ``r`` of ``rs`` (n, 3): (n, 3)."""
    w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
    r0, r1, r2 = rs[:, 0], rs[:, 1], rs[:, 2]
    out = np.empty((len(rs), 3))
    out[:, 0] = w1 * r2 - w2 * r1
    out[:, 1] = w2 * r0 - w0 * r2
    out[:, 2] = w0 * r1 - w1 * r0
    return out
