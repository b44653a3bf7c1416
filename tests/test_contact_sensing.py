"""sim.contact_sensing (thesis Appendix B) against its own forward model, m = T n + r × f (Eq. B.3):
random soft contacts on a cylindrical (Eq. B.16) and a spherical fingertip are recovered exactly."""
from __future__ import annotations

import numpy as np
import pytest

from sim.contact_kernel import cubic_roots
from sim.contact_sensing import cylinder_contact, object_centre, sphere_contact

R = 0.01


def pushing_force(rng, normal, mu=0.8):
    """A force on the fingertip pressing into it (against the outward normal), inside a cone."""
    t = rng.normal(size=3)
    t -= (t @ normal) * normal
    t *= rng.uniform(0, mu) / np.linalg.norm(t)
    return rng.uniform(0.2, 3.0) * (-normal + t)


@pytest.mark.parametrize("torsion", [0.0, 1e-3])
def test_sphere_contact_recovers_the_point(torsion):
    rng = np.random.default_rng(4)
    for _ in range(200):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        r = R * n
        f = pushing_force(rng, n)
        m = torsion * rng.uniform(-1, 1) * n + np.cross(r, f)
        np.testing.assert_allclose(sphere_contact(f, m, R), r, atol=1e-9)


def test_the_compiled_cubic_roots_are_numpys_bit_for_bit():
    # sphere_contact's cubic in K² on random soft contacts: the compiled companion-matrix roots are
    # numpy.roots's (the contact points of the control loops stay the same bits); complex roots raise.
    rng = np.random.default_rng(11)
    for _ in range(300):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        f = pushing_force(rng, n)
        m = 1e-3 * rng.uniform(-1, 1) * n + np.cross(R * n, f)
        ff, mm, fm = f @ f, m @ m, f @ m
        cubic = np.array([-R * R, mm - 2 * R * R * ff, ff * mm + fm * fm - R * R * ff * ff, fm * fm * ff])
        np.testing.assert_array_equal(cubic_roots(cubic), np.roots(cubic))
    with pytest.raises(ValueError):
        cubic_roots(np.array([1.0, 0.0, 0.0, 1.0]))  # s³ + 1: one real root, two complex


@pytest.mark.parametrize("torsion", [0.0, 1e-3])
def test_cylinder_contact_is_eq_b16(torsion):
    rng = np.random.default_rng(5)
    for _ in range(200):
        angle = rng.uniform(0, 2 * np.pi)
        n = np.array([np.cos(angle), np.sin(angle), 0.0])
        r = R * n + np.array([0, 0, rng.uniform(-0.01, 0.01)])
        f = pushing_force(rng, n)
        m = torsion * rng.uniform(-1, 1) * n + np.cross(r, f)
        np.testing.assert_allclose(cylinder_contact(f, m, R), r, atol=1e-9)


def test_object_centre_from_contacts_on_a_cylinder():
    centre = np.array([0.003, -0.002, 0.25])
    angles = np.array([0.1, 1.9, 3.3, 4.6])
    points = centre + 0.025 * np.stack([np.cos(angles), np.sin(angles), np.zeros(4)], axis=1)
    normals = centre - points
    np.testing.assert_allclose(object_centre(points, normals), centre, atol=1e-9)
    # Two facing contacts: their shared line, at its midpoint between them.
    np.testing.assert_allclose(object_centre([points[0], 2 * centre - points[0]],
                                             [normals[0], -normals[0]]), centre, atol=1e-7)


def test_no_force_is_one_clear_error():
    with pytest.raises(ValueError, match="no force"):
        sphere_contact(np.zeros(3), np.zeros(3), R)
