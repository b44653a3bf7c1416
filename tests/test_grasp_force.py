"""sim.grasp_force (thesis Eqs. 6.5–6.7) against closed-form grasps.

References are hand-derived statics: a weight W carried by k fingertips in a horizontal ring
needs Σ normal ≥ W/μ (each carries W/k at the edge of its cone); a moment about the line
through two antipodal soft contacts can be carried only by their torsional moments,
|s_i| ≤ γ·normal, so each normal ≥ M/(2γ).  On random grasps, the least cost that
scipy's linprog finds over the forces themselves inside the cones' facets (``facet_reference``).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from sim.grasp_force import distribute, tangent_basis

R = 0.025


def ring(k: int):
    angles = 2 * np.pi * np.arange(k) / k
    points = R * np.stack([np.cos(angles), np.sin(angles), np.zeros(k)], axis=1)
    return points, -points / R  # inward normals


def balance(result, points, force, moment, normals=None):
    np.testing.assert_allclose(result.forces.sum(axis=0), -np.asarray(force), atol=1e-9)
    normals = -points / np.linalg.norm(points, axis=1, keepdims=True) if normals is None else normals
    total = np.cross(points, result.forces).sum(axis=0) + (result.torsion[:, None] * normals).sum(axis=0)
    np.testing.assert_allclose(total, -np.asarray(moment), atol=1e-9)


@pytest.mark.parametrize("k", [2, 3, 4])
@pytest.mark.parametrize("mu", [0.5, 1.0])
def test_a_weight_in_a_ring_of_fingertips_takes_w_over_k_mu_each(k, mu):
    weight = 0.49
    points, normals = ring(k)
    result = distribute(points, normals, (0, 0, -weight), (0, 0, 0), mu, 0.005, min_normal_n=0.01)
    balance(result, points, (0, 0, -weight), (0, 0, 0))
    assert result.normal.sum() == pytest.approx(weight / mu, rel=1e-6)
    if k == 2:  # two contacts: the in-plane balance forces equal normals, each at its cone's edge
        np.testing.assert_allclose(result.normal, weight / (2 * mu), rtol=1e-6)
        np.testing.assert_allclose(result.forces[:, 2], weight / 2, rtol=1e-6)


def test_the_margin_holds_when_the_load_needs_less():
    points, normals = ring(3)
    result = distribute(points, normals, (0, 0, -0.01), (0, 0, 0), 1.0, 0.005, min_normal_n=0.5)
    np.testing.assert_allclose(result.normal, 0.5, rtol=1e-6)
    balance(result, points, (0, 0, -0.01), (0, 0, 0))


def test_a_moment_about_the_grasp_axis_is_carried_by_the_soft_finger_moments():
    points, normals = ring(2)  # contacts on ±x: only s_i resists a moment about x
    moment, gamma = (0.004, 0.0, 0.0), 0.005
    result = distribute(points, normals, (0, 0, 0), moment, 1.0, gamma, min_normal_n=0.01)
    np.testing.assert_allclose(result.normal, 0.004 / (2 * gamma), rtol=1e-6)
    np.testing.assert_allclose(np.abs(result.torsion), 0.002, rtol=1e-6)
    balance(result, points, (0, 0, 0), moment)
    with pytest.raises(ValueError, match="friction cones"):  # point contacts (γ = 0) cannot
        distribute(points, normals, (0, 0, 0), moment, 1.0, 0.0, min_normal_n=0.01)


def test_random_grasps_balance_inside_the_linearised_cones():
    rng = np.random.default_rng(3)
    mu = 0.8
    for _ in range(20):
        points, normals = ring(4)
        points = points + rng.normal(0, 0.002, points.shape)
        force, moment = rng.normal(0, 0.3, 3), rng.normal(0, 0.002, 3)
        result = distribute(points, normals, force, moment, mu, 0.005, min_normal_n=0.05)
        balance(result, points, force, moment, normals)
        unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        along = (result.forces * unit).sum(axis=1)
        tangential = np.linalg.norm(result.forces - along[:, None] * unit, axis=1)
        assert np.all(along >= 0.05 - 1e-9) and np.all(tangential <= mu * along + 1e-9)  # Eq. 6.7


def test_bad_input_is_one_clear_error():
    with pytest.raises(ValueError, match="points and normals"):
        distribute(np.zeros((2, 3)), np.zeros((3, 3)), (0, 0, 0), (0, 0, 0), 1.0, 0.0, 0.1)


def test_the_load_is_shared_not_twisted():
    # Four fingertips at the margin carry a small weight: the least largest shear gives each W/4,
    # not opposed up and down forces that also balance (the LP's normal cost alone is indifferent).
    points, normals = ring(4)
    result = distribute(points, normals, (0, 0, -0.49), (0, 0, 0), 0.7, 0.005, min_normal_n=2.0)
    np.testing.assert_allclose(result.forces[:, 2], 0.49 / 4, atol=1e-6)
    np.testing.assert_allclose(result.normal, 2.0, rtol=1e-6)


def facet_reference(points, normals, force, moment, mu, gamma, margin, edges=8):
    """The same least cost by scipy's linprog over a different parametrisation: the forces f_i
    themselves (not cone generators), inside the inscribed edges-gon cone written by its facets (the
    polygon with vertices μ(cos φ_k, sin φ_k) has its facets at μ cos(π/edges) from the axis).
    Returns linprog's optimum of Σ n_i·f_i + 0.01 max|f_i·t|, or None where nothing balances."""
    c = len(points)
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    width = 4 * c + 1  # f (c·3), s (c), t_max
    rows, rhs = [], []

    def add(i, on_force, on_torsion=0.0, on_t_max=0.0, bound=0.0):
        row = np.zeros(width)
        row[3 * i:3 * i + 3], row[3 * c + i], row[-1] = on_force, on_torsion, on_t_max
        rows.append(row)
        rhs.append(bound)

    for i in range(c):
        helper = np.array([0.0, 0.0, 1.0]) if abs(n[i, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        t2 = helper - helper.dot(n[i]) * n[i]
        t2 /= np.linalg.norm(t2)
        t1 = np.cross(t2, n[i])
        for k in range(edges):
            middle = 2 * np.pi * (k + 0.5) / edges
            add(i, np.cos(middle) * t1 + np.sin(middle) * t2 - mu * np.cos(np.pi / edges) * n[i])
        for tangent in (t1, t2):
            add(i, tangent, on_t_max=-1.0)
            add(i, -tangent, on_t_max=-1.0)
        add(i, -n[i], bound=-margin)
        add(i, -gamma * n[i], on_torsion=1.0)
        add(i, -gamma * n[i], on_torsion=-1.0)
    equality = np.zeros((6, width))
    for i in range(c):
        equality[:3, 3 * i:3 * i + 3] = np.eye(3)
        equality[3:, 3 * i:3 * i + 3] = np.array([np.cross(points[i], e) for e in np.eye(3)]).T
        equality[3:, 3 * c + i] = n[i]
    cost = np.concatenate([n.ravel(), np.zeros(c), [0.01]])
    result = linprog(cost, A_ub=np.array(rows), b_ub=rhs, A_eq=equality, b_eq=-np.concatenate([force, moment]),
                     bounds=[(None, None)] * (4 * c) + [(0, None)], method="highs")
    return result.fun if result.status == 0 else None


def test_the_optimum_is_scipy_linprogs_over_the_cone_facets():
    # Random grasps, 2–4 contacts anywhere on a sphere (some with normals near ±z, the other tangent
    # basis), wrenches large enough that some cases cannot be balanced: both must agree on which, and
    # where they can, on the least cost (the optimal forces need not be unique with 3–4 contacts).
    rng = np.random.default_rng(18)
    solved = unbalanced = 0
    for _ in range(60):
        c = int(rng.integers(2, 5))
        directions = rng.normal(size=(c, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        points, normals = R * directions, -directions * rng.uniform(0.5, 2.0, (c, 1))  # normals need not be unit
        force, moment = rng.normal(0, 1.0, 3), rng.normal(0, 0.01, 3)
        mu, gamma, margin = rng.uniform(0.3, 1.2), rng.choice([0.0, 0.005]), rng.uniform(0.0, 1.0)
        reference = facet_reference(points, normals, force, moment, mu, gamma, margin)
        if reference is None:
            unbalanced += 1
            with pytest.raises(ValueError, match="friction cones"):
                distribute(points, normals, force, moment, mu, gamma, margin)
            continue
        solved += 1
        result = distribute(points, normals, force, moment, mu, gamma, margin)
        unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        balance(result, points, force, moment, unit)
        t1, t2 = tangent_basis(unit)
        largest_shear = np.abs(np.concatenate([(result.forces * t1).sum(axis=1), (result.forces * t2).sum(axis=1)])).max()
        assert result.normal.sum() + 0.01 * largest_shear == pytest.approx(reference, rel=1e-7, abs=1e-9)
    assert solved >= 20 and unbalanced >= 5  # both kinds of case were met
