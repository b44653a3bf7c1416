"""Intrinsic contact sensing (the thesis' Appendix B, after Bicchi): where a soft fingertip touches,
from its force/torque sensor alone, and the object centre those contacts imply.

A soft contact passes a force f and a moment T·n along the fingertip's outward normal n at
the contact point r, so the sensor (origin at the fingertip's centre) reads m = T·n + r × f
(Eq. B.3).  ``cylinder_contact`` is Eq. B.16 for the thesis' cylindrical fingertip (axis z,
radius R).  Our hand's fingertips are spheres; ``sphere_contact`` is the same derivation with
S(r) = |r|² − R²: n = r/R, m = K·r + r × f (K = T/R), so r = (K² m + K f × m + (f·m) f) /
(K (K² + |f|²)) and |r| = R gives a cubic in K²; sign K = −sign(f·m), as B.15 (f·r ≤ 0:
the object pushes on the fingertip).  Where f·m → 0 (no torsion) the limit is the point
contact, r on the line of f.  A robot hand's capsule fingertip (``capsule_contact``) is a
cylinder between two spheres: each part's solution is tried, and the one on its own part kept.
"""
from __future__ import annotations

import numpy as np

from .contact_kernel import cubic_roots, sphere_candidate
from .vec3 import cross

# Below this torsional moment (N m) the contact is solved as a point contact (K → 0).
POINT_CONTACT_TORQUE_NM = 1e-9


def cylinder_contact(force, moment, radius: float) -> np.ndarray:
    """Eq. B.16: contact point (sensor frame) on a cylindrical fingertip x² + y² = R²."""
    f, m = np.asarray(force, float), np.asarray(moment, float)
    f_plane = np.array([f[0], f[1], 0.0])
    fm = float(f @ m)
    denominator = radius ** 2 * (f_plane @ f_plane) - m[2] ** 2
    if denominator <= 0:
        raise ValueError("force/moment reading is not one contact on this fingertip (Eq. B.14 has no root)")
    k = -np.sign(fm) * abs(fm) / np.sqrt(denominator)  # B.14 with B.15's sign
    if abs(k) * radius < POINT_CONTACT_TORQUE_NM:
        # The K → 0 limit, m = r × f: r = f × m / |f|² + λ f with |r'| = R and f·r' ≤ 0 (smaller λ).
        base = cross(f, m) / (f @ f)
        a, b, c = f_plane @ f_plane, 2 * base[:2] @ f[:2], base[:2] @ base[:2] - radius ** 2
        return base + (-b - np.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a) * f
    e_z_m = np.array([0.0, 0.0, m[2]])
    return (k * k * e_z_m + k * cross(f_plane, m) + fm * f) / (k * (f_plane @ f_plane))


def sphere_contact(force, moment, radius: float) -> np.ndarray:
    """Contact point (sensor frame, origin at the centre) on a spherical fingertip |r| = R."""
    f, m = np.asarray(force, float), np.asarray(moment, float)
    ff, mm, fm = float(f @ f), float(m @ m), float(f @ m)
    if ff <= 0:
        raise ValueError("no force on the fingertip: no contact to locate")
    f_cross_m = cross(f, m)
    r2 = radius ** 2
    # |K² m + K f×m + (f·m) f|² = R² K² (K² + |f|²)², a cubic in s = K².
    cubic = np.array([-r2, mm - 2 * r2 * ff, ff * mm + fm * fm - r2 * ff * ff, fm * fm * ff])
    try:
        roots = cubic_roots(cubic) if fm != 0 else np.zeros(0)  # (fm = 0: no torsion, a point contact)
    except ValueError:  # complex roots: only their real ones can be K²
        roots = np.roots(cubic)
        roots = roots.real[np.abs(roots.imag) <= 1e-12 * np.maximum(1.0, np.abs(roots.real))]
    found, r = sphere_candidate(roots, f, m, f_cross_m, ff, fm, radius, POINT_CONTACT_TORQUE_NM)
    if found:
        return r
    # Point contact: r = f × m / |f|² + λ f, |r| = R, λ < 0 (f·r ≤ 0).
    base = f_cross_m / ff
    lam = -np.sqrt(max(r2 - base @ base, 0.0) / ff)
    return base + lam * f


def capsule_contact(force, moment, radius: float, half_length: float) -> np.ndarray:
    """Contact point (capsule frame: origin at its centre, axis z) on a capsule fingertip of this
    radius whose cylinder runs from z = −half_length to +half_length; the moment is about the
    centre.  The cylinder's solution (Eq. B.16) holds if it lands within the cylinder; else a cap's
    (``sphere_contact`` about that cap's centre) on the cap's own hemisphere."""
    f, m = np.asarray(force, float), np.asarray(moment, float)
    try:
        on_cylinder = cylinder_contact(f, m, radius)
    except ValueError:
        on_cylinder = None
    if on_cylinder is not None and abs(on_cylinder[2]) <= half_length and f @ on_cylinder <= 0:
        return on_cylinder
    best = None
    for side in (1.0, -1.0):
        centre = np.array([0.0, 0.0, side * half_length])
        r = sphere_contact(f, m - cross(centre, f), radius)
        # how far the point lies off its hemisphere (0 on it), then how well it explains the moment
        off = max(0.0, -side * r[2])
        point = centre + r
        score = (off, float(np.linalg.norm(m - cross(point, f) - (m - cross(point, f)) @ r / radius * r / radius)))
        if best is None or score < best[0]:
            best = (score, point)
    return best[1]


def object_centre(points, normals, parallel_tolerance: float = 0.05) -> np.ndarray:
    """Least-squares point nearest every contact's normal line in the horizontal plane (the axis of a
    vertical cylinder) and the contacts' mean height.  Along a direction the lines hardly constrain
    (two facing contacts: within ~13° of parallel) it takes the contacts' mean there instead
    (a truncated least squares; for facing contacts on a circle that is the centre to R·δ²/8)."""
    points, normals = np.atleast_2d(np.asarray(points, float)), np.atleast_2d(np.asarray(normals, float))
    mean = points.mean(axis=0)
    a, b = np.zeros((2, 2)), np.zeros(2)
    for p, n in zip(points, normals):
        n2 = n[:2] / np.linalg.norm(n[:2])
        projector = np.eye(2) - np.outer(n2, n2)
        a, b = a + projector, b + projector @ (p[:2] - mean[:2])
    eigenvalues, vectors = np.linalg.eigh(a)
    kept = eigenvalues > parallel_tolerance * len(points)
    xy = mean[:2] + vectors[:, kept] @ ((vectors[:, kept].T @ b) / eigenvalues[kept])
    return np.array([xy[0], xy[1], mean[2]])
