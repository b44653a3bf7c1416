"""The grasping fingers' forces of the thesis' Eqs. 6.5–6.7, as a small linear program.

Soft-finger contact i at r_i (from the object's reference point) with inward unit normal
n_i passes a force f_i and a torsional moment s_i n_i.  The grasping fingers balance the
rest of the wrench on the object (Eq. 6.5: Σ f_i = −f_e; Eq. 6.6: Σ r_i × f_i + s_i n_i =
−m_e, with the manipulation fingers' forces and moments folded into f_e, m_e).  Eq. 6.7's
cone n_i·f_i ≥ ‖f_i‖/√(1+μ²) is linearised by ``edges`` generators inscribed in it (so a
solution is inside the true cone), and the torsional moment is bounded by |s_i| ≤ γ n_i·f_i
(γ: MuJoCo's torsional friction length).  Among the forces that balance, the LP takes the
least total normal force with every normal force at least ``min_normal_n`` (the margin that
keeps each fingertip pressed on), and among those the one whose largest tangential component
is least (it shares the load instead of twisting the object with opposed shear forces).  The
thesis does not say how it chose among balancing forces; this choice is ours.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog


@dataclass(frozen=True)
class GraspForces:
    forces: np.ndarray  # (contacts, 3) force of each fingertip on the object
    torsion: np.ndarray  # (contacts,) s_i, moment along n_i
    normal: np.ndarray  # (contacts,) n_i · f_i


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents t1, t2 with (t1, t2, n) right-handed; t2 is as near world z as n allows."""
    n = normal / np.linalg.norm(normal)
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t2 = helper - (helper @ n) * n
    t2 /= np.linalg.norm(t2)
    return np.cross(t2, n), t2


def distribute(points, normals, wrench_force, wrench_moment, friction: float, torsion_m: float,
               min_normal_n: float, edges: int = 8) -> GraspForces:
    """Forces of the grasping fingers that cancel the object's wrench (f_e, m_e about the origin of
    ``points``).  Raises ValueError where no forces inside the cones balance it."""
    points, normals = np.atleast_2d(np.asarray(points, float)), np.atleast_2d(np.asarray(normals, float))
    n_contacts = len(points)
    if n_contacts == 0 or normals.shape != points.shape:
        raise ValueError(f"need matching (contacts, 3) points and normals, got {points.shape} and {normals.shape}")
    if friction <= 0 or torsion_m < 0 or min_normal_n < 0 or edges < 3:
        raise ValueError("friction must be > 0, torsion_m and min_normal_n >= 0, edges >= 3")
    angles = 2 * np.pi * np.arange(edges) / edges
    # Inscribed polygon: generator k = n + μ (cos φ_k t1 + sin φ_k t2), unit normal part.
    generators, unit_normals = [], []
    for normal in normals:
        n = normal / np.linalg.norm(normal)
        t1, t2 = tangent_basis(n)
        generators.append(n[None, :] + friction * (np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2))
        unit_normals.append(n)
    generators, unit_normals = np.array(generators), np.array(unit_normals)  # (c, k, 3), (c, 3)
    n_lambda = n_contacts * edges
    n_vars = n_lambda + n_contacts + 1
    # Variables: λ (c·k), then s (c), then the largest tangential component t_max.
    equality = np.zeros((6, n_vars))
    for i in range(n_contacts):
        columns = slice(i * edges, (i + 1) * edges)
        equality[:3, columns] = generators[i].T
        equality[3:, columns] = np.cross(points[i], generators[i]).T
        equality[3:, n_lambda + i] = unit_normals[i]
    target = -np.concatenate([np.asarray(wrench_force, float), np.asarray(wrench_moment, float)])
    # Each generator's normal part is 1, so n_i·f_i = Σ_k λ_ik.
    rows = []
    bounds_rhs = []
    for i in range(n_contacts):
        columns = slice(i * edges, (i + 1) * edges)
        for tangent in tangent_basis(unit_normals[i]):
            for sign in (1.0, -1.0):  # ±f_i·t − t_max ≤ 0
                row = np.zeros(n_vars)
                row[columns] = sign * (generators[i] @ tangent)
                row[-1] = -1.0
                rows.append(row)
                bounds_rhs.append(0.0)
        normal_row = np.zeros(n_vars)
        normal_row[columns] = 1.0
        rows.append(-normal_row)  # −n·f ≤ −margin
        bounds_rhs.append(-min_normal_n)
        for sign in (1.0, -1.0):  # ±s_i − γ n·f ≤ 0
            row = -torsion_m * normal_row
            row[n_lambda + i] = sign
            rows.append(row)
            bounds_rhs.append(0.0)
    # Normal force first; t_max's weight is small enough not to buy shear with extra squeeze.
    cost = np.concatenate([np.ones(n_lambda), np.zeros(n_contacts), [0.01]])
    bounds = [(0, None)] * n_lambda + [(None, None)] * n_contacts + [(0, None)]
    result = linprog(cost, A_ub=np.array(rows), b_ub=np.array(bounds_rhs), A_eq=equality, b_eq=target,
                     bounds=bounds, method="highs")
    if result.status != 0:
        raise ValueError(f"no grasp forces inside the friction cones balance the object ({result.message})")
    lam = result.x[:n_lambda].reshape(n_contacts, edges)
    forces = np.einsum("ck,ckj->cj", lam, generators)
    return GraspForces(forces=forces, torsion=result.x[n_lambda:n_lambda + n_contacts], normal=lam.sum(axis=1))
