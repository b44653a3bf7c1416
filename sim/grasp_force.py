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

The controller solves this every control step, so the LP goes to HiGHS (highspy) directly, built
with numpy and cold on each call with the options ``scipy.optimize.linprog(method="highs")`` gives
it (and one thread): linprog's optimum (bit for bit on every call of a disturbance run) in about a quarter of the
time (bench/bench_grasp_force.py).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import highspy
import numpy as np

from .vec3 import cross


@dataclass(frozen=True)
class GraspForces:
    forces: np.ndarray  # (contacts, 3) force of each fingertip on the object
    torsion: np.ndarray  # (contacts,) s_i, moment along n_i
    normal: np.ndarray  # (contacts,) n_i · f_i


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents t1, t2 with (t1, t2, n) right-handed; t2 is as near world z as n allows.

    ``normal`` may be one (3,) vector or a (contacts, 3) stack (then the tangents are stacks too)."""
    n = normal / np.linalg.norm(normal, axis=-1, keepdims=True)
    helper = np.where(np.abs(n[..., 2:]) < 0.9, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0))
    t2 = helper - (helper * n).sum(axis=-1, keepdims=True) * n
    t2 /= np.linalg.norm(t2, axis=-1, keepdims=True)
    return cross(t2, n), t2


class _Solver(threading.local):
    """One HiGHS instance per thread, reused: its options are set once, and each ``passModel``
    replaces the model and clears the previous solve, so every solve starts cold, as
    ``scipy.optimize.linprog(method="highs")`` does with the same options.  One thread: the dual
    simplex of so small an LP is serial anyway, and HiGHS's idle pool threads cost as much CPU
    time again as the solve."""

    def __init__(self):
        self.highs = highspy.Highs()
        for option, value in (("output_flag", False), ("presolve", "on"), ("threads", 1)):
            self.highs.setOptionValue(option, value)


_SOLVER = _Solver()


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
    unit_normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    t1, t2 = tangent_basis(unit_normals)
    # Inscribed polygon: generator k = n + μ (cos φ_k t1 + sin φ_k t2), unit normal part.
    generators = unit_normals[:, None, :] + friction * (np.cos(angles)[None, :, None] * t1[:, None, :]
                                                       + np.sin(angles)[None, :, None] * t2[:, None, :])
    n_lambda = n_contacts * edges
    n_vars = n_lambda + n_contacts + 1
    # Variables: λ (c·k), then s (c), then the largest tangential component t_max.  Rows: per contact
    # ±f_i·t1 − t_max ≤ 0, ±f_i·t2 − t_max ≤ 0, −n·f ≤ −margin, ±s_i − γ n·f ≤ 0 (each generator's
    # normal part is 1, so n_i·f_i = Σ_k λ_ik); then the six balance rows.
    per_contact = 7
    n_rows = per_contact * n_contacts + 6
    a = np.zeros((n_rows, n_vars))
    upper = np.zeros(n_rows)
    lower = np.full(n_rows, -np.inf)
    contact = np.arange(n_contacts)
    shear = np.stack([generators @ t[:, :, None] for t in (t1, t2)], axis=1)[..., 0]  # (c, 2, k)
    on_lambda = np.empty((n_contacts, per_contact, edges))
    on_lambda[:, 0:4:2], on_lambda[:, 1:4:2] = shear, -shear
    on_lambda[:, 4], on_lambda[:, 5:] = -1.0, -torsion_m
    blocks = a[:per_contact * n_contacts].reshape(n_contacts, per_contact, n_vars)  # views of a
    blocks[:, :, :n_lambda].reshape(n_contacts, per_contact, n_contacts, edges)[contact, :, contact] = on_lambda
    blocks[:, :4, -1] = -1.0
    blocks[contact, 5, n_lambda + contact] = 1.0
    blocks[contact, 6, n_lambda + contact] = -1.0
    upper[4:per_contact * n_contacts:per_contact] = -min_normal_n
    balance = a[per_contact * n_contacts:]
    balance[:3, :n_lambda] = generators.reshape(n_lambda, 3).T
    balance[3:, :n_lambda] = cross(points[:, None, :], generators).reshape(n_lambda, 3).T
    balance[3:, n_lambda:n_lambda + n_contacts] = unit_normals.T
    lower[per_contact * n_contacts:] = upper[per_contact * n_contacts:] = -np.concatenate(
        [np.asarray(wrench_force, float), np.asarray(wrench_moment, float)])
    # Normal force first; t_max's weight is small enough not to buy shear with extra squeeze.
    cost = np.concatenate([np.ones(n_lambda), np.zeros(n_contacts), [0.01]])
    col_lower = np.concatenate([np.zeros(n_lambda), np.full(n_contacts, -np.inf), [0.0]])
    x = _solve(cost, col_lower, np.full(n_vars, np.inf), a, lower, upper)
    if x is None:
        raise ValueError("no grasp forces inside the friction cones balance the object")
    lam = x[:n_lambda].reshape(n_contacts, edges)
    forces = np.einsum("ck,ckj->cj", lam, generators)
    return GraspForces(forces=forces, torsion=x[n_lambda:n_lambda + n_contacts], normal=lam.sum(axis=1))


def _solve(cost, col_lower, col_upper, a, row_lower, row_upper, tolerance: float = 1e-9) -> np.ndarray | None:
    """min cost·x subject to row_lower ≤ a x ≤ row_upper, col_lower ≤ x ≤ col_upper, by HiGHS; None where
    it finds no optimum, or (as scipy's linprog judges it) its optimum misses a bound by more than
    ``tolerance``."""
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = a.shape[1], a.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, col_lower, col_upper
    lp.row_lower_, lp.row_upper_ = row_lower, row_upper
    columns, rows = np.nonzero(a.T)  # column-wise, without the zeros
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = a.shape[1], a.shape[0]
    lp.a_matrix_.start_ = np.searchsorted(columns, np.arange(a.shape[1] + 1))
    lp.a_matrix_.index_ = rows
    lp.a_matrix_.value_ = a[rows, columns]
    highs = _SOLVER.highs
    highs.passModel(lp)
    highs.run()
    if highs.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    solution = highs.getSolution()
    x, row_value = np.array(solution.col_value), np.array(solution.row_value)
    if ((x < col_lower - tolerance) | (x > col_upper + tolerance)).any() or (
            (row_value < row_lower - tolerance) | (row_value > row_upper + tolerance)).any():
        return None
    return x
