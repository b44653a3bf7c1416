"""The cross product of 3-vectors for the control loops.

``numpy.cross`` spends some 20 µs per call moving axes around a product of a few nanoseconds, and
the fingertip controller takes several per control step (contact sensing, the grasp-force LP).
``cross`` computes the same components with the same floating-point operations (a1·b2 − a2·b1,
…), so its results are numpy.cross's bit for bit.
"""
from __future__ import annotations

import numpy as np


def cross(a, b) -> np.ndarray:
    """a × b over the last axis, the leading axes broadcast as numpy.cross broadcasts them."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.ndim == 1 and b.ndim == 1:
        (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
