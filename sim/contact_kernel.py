"""The compiled part of ``sim.contact_sensing.sphere_contact``: its cubic's roots and the choice of
the contact point among them.

The control loops locate a contact per touching fingertip every control period, and
``numpy.roots`` on a cubic costs some 60 µs of array handling around a 3×3 eigenvalue problem.
``cubic_roots`` builds the same companion matrix and takes its eigenvalues by the same LAPACK
routine (dgeev; numba's from SciPy's OpenBLAS, numpy's from its own build): its roots were
``numpy.roots``'s bit for bit on every contact tested (tests/test_contact_sensing.py).  numba's
eigvals of a real matrix cannot return complex eigenvalues (it raises ``ValueError``), so those
cubics are left to numpy.  ``sphere_candidate`` is sphere_contact's loop over the roots, its dot
products and norm written out (numpy's may differ in the last bit; no derived file did).
Compiled on first use and cached on disk (``cache=True``); no fastmath.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def cubic_roots(coefficients):
    """The roots of c0 s³ + c1 s² + c2 s + c3 (c0 ≠ 0, c3 ≠ 0) as ``numpy.roots`` gives them, real;
    ``ValueError`` where some are complex."""
    companion = np.zeros((3, 3))
    companion[1, 0] = 1.0
    companion[2, 1] = 1.0
    for j in range(3):
        companion[0, j] = -coefficients[j + 1] / coefficients[0]
    return np.linalg.eigvals(companion)


@njit(cache=True, nogil=True)
def sphere_candidate(roots, f, m, f_cross_m, ff, fm, radius, point_torque):
    """Among the positive roots s = K², the contact r = (K² m + K f×m + (f·m) f) / (K (K² + |f|²))
    with f·r ≤ 0 that best explains the moment (m − K r − r × f least); (False, 0) where none
    qualifies (then the contact is a point contact)."""
    best, best_r = np.inf, np.zeros(3)
    for s in roots:
        if s <= 0:
            continue
        k = -np.sign(fm) * np.sqrt(s)
        if abs(k) * radius < point_torque:
            continue
        denominator = k * (k * k + ff)
        r = (k * k * m + k * f_cross_m + fm * f) / denominator
        if f[0] * r[0] + f[1] * r[1] + f[2] * r[2] <= 1e-12:
            residual = np.array([m[0] - k * r[0] - (r[1] * f[2] - r[2] * f[1]),
                                 m[1] - k * r[1] - (r[2] * f[0] - r[0] * f[2]),
                                 m[2] - k * r[2] - (r[0] * f[1] - r[1] * f[0])])
            norm = np.sqrt(residual[0] ** 2 + residual[1] ** 2 + residual[2] ** 2)
            if norm < best:
                best, best_r = norm, r
    return best < np.inf, best_r
