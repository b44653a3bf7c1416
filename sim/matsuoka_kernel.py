"""The compiled RK4 kernel of the Matsuoka equations (Eqs. 5.1–5.3), for batches of networks.

``sim/matsuoka.py`` states the equations (``_derivatives``, numpy) and owns the API; this
module is the same right-hand side written as scalar loops and compiled with numba, because
the networks are tiny (N ≤ 8): a numpy step over a (P, N) batch costs some 25 array
operations of a few microseconds each whatever P is, while the compiled step costs what the
arithmetic costs.  ``_derivatives`` stays the reference the tests compare this kernel with.

Compiled on first use and cached on disk (``cache=True``: numba's cache next to this file,
or its user-wide cache where the package folder is read-only), so later processes load it
in milliseconds.  No ``fastmath``: results are the same bits on every run.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _rhs(u, v, u0, beta, inv_tau, inv_tau_prime, weights, feedback, du, dv):
    """du/dt, dv/dt of one network into ``du``, ``dv`` (Eqs. 5.1–5.3; inhibition enters as −Σ a_ij y_j);
    u0, β, 1/τ, 1/τ′ scalars, weights (N, N)."""
    n = u.shape[0]
    for i in range(n):
        inhibition = 0.0
        for j in range(n):
            if u[j] > 0.0:
                inhibition += weights[i, j] * u[j]
        y = u[i] if u[i] > 0.0 else 0.0
        du[i] = (u0 - u[i] - beta * v[i] - inhibition + feedback[i]) * inv_tau
        dv[i] = (y - v[i]) * inv_tau_prime


@njit(cache=True, nogil=True)
def step(u, v, dt, u0s, betas, inv_taus, inv_tau_primes, weights_all, row, feedback, work):
    """One classical RK4 step of network ``row`` of a batch, in place: u, v, feedback (N,); the
    parameters in ``sim.matsuoka.KernelParams``' layout ((P,) u0, β, 1/τ, 1/τ′, (P, N, N) weights);
    ``work`` (10, N) scratch."""
    n = u.shape[0]
    u0, beta, inv_tau, inv_tau_prime, weights = u0s[row], betas[row], inv_taus[row], inv_tau_primes[row], weights_all[row]
    k1u, k1v, k2u, k2v, k3u, k3v, k4u, k4v, pu, pv = (work[0], work[1], work[2], work[3], work[4],
                                                      work[5], work[6], work[7], work[8], work[9])
    half = 0.5 * dt
    _rhs(u, v, u0, beta, inv_tau, inv_tau_prime, weights, feedback, k1u, k1v)
    for i in range(n):
        pu[i] = u[i] + half * k1u[i]
        pv[i] = v[i] + half * k1v[i]
    _rhs(pu, pv, u0, beta, inv_tau, inv_tau_prime, weights, feedback, k2u, k2v)
    for i in range(n):
        pu[i] = u[i] + half * k2u[i]
        pv[i] = v[i] + half * k2v[i]
    _rhs(pu, pv, u0, beta, inv_tau, inv_tau_prime, weights, feedback, k3u, k3v)
    for i in range(n):
        pu[i] = u[i] + dt * k3u[i]
        pv[i] = v[i] + dt * k3v[i]
    _rhs(pu, pv, u0, beta, inv_tau, inv_tau_prime, weights, feedback, k4u, k4v)
    sixth = dt / 6.0
    for i in range(n):
        u[i] = u[i] + sixth * (k1u[i] + 2.0 * (k2u[i] + k3u[i]) + k4u[i])
        v[i] = v[i] + sixth * (k1v[i] + 2.0 * (k2v[i] + k3v[i]) + k4v[i])


@njit(cache=True, nogil=True)
def rk4_steps(u, v, dt, n_steps, u0, beta, inv_tau, inv_tau_prime, weights, feedback):
    """Advance every network of a batch by ``n_steps`` RK4 steps in place, feedback held.

    u, v, feedback: (P, N); the parameters as ``sim.matsuoka.KernelParams`` lays them out.
    """
    p, n = u.shape
    work = np.empty((10, n))
    for _ in range(n_steps):
        for row in range(p):
            step(u[row], v[row], dt, u0, beta, inv_tau, inv_tau_prime, weights, row, feedback[row], work)


@njit(cache=True, nogil=True)
def rk4_steps_recording(u, v, dt, n_steps, first_recorded, u0, beta, inv_tau, inv_tau_prime, weights):
    """``rk4_steps`` without feedback, recording every step from ``first_recorded`` on in which
    some u_i of a network changes sign (the touch onsets and offsets).

    Returns (step, row, u_left, v_left, u_right, v_right): per recorded (step, network), the step
    index of the left end and the states at both ends, for locating the crossings inside the step.
    """
    p, n = u.shape
    work = np.empty((10, n))
    zero = np.zeros(n)
    capacity = 1024
    steps = np.empty(capacity, np.int64)
    rows = np.empty(capacity, np.int64)
    states = np.empty((capacity, 4, n))
    count = 0
    left_u, left_v = np.empty(n), np.empty(n)
    for k in range(n_steps):
        for row in range(p):
            u_row, v_row = u[row], v[row]
            recording = k >= first_recorded
            if recording:
                left_u[:] = u_row
                left_v[:] = v_row
            step(u_row, v_row, dt, u0, beta, inv_tau, inv_tau_prime, weights, row, zero, work)
            if recording:
                crossed = False
                for i in range(n):
                    if (left_u[i] > 0.0) != (u_row[i] > 0.0):
                        crossed = True
                        break
                if crossed:
                    if count == capacity:
                        capacity *= 2
                        steps = _grown(steps, capacity)
                        rows = _grown(rows, capacity)
                        states = _grown(states, capacity)
                    steps[count], rows[count] = k, row
                    states[count, 0], states[count, 1] = left_u, left_v
                    states[count, 2], states[count, 3] = u_row, v_row
                    count += 1
    return (steps[:count], rows[:count], states[:count, 0], states[:count, 1], states[:count, 2],
            states[:count, 3])


@njit(cache=True)
def _grown(array, capacity):
    grown = np.empty((capacity,) + array.shape[1:], array.dtype)
    grown[:array.shape[0]] = array
    return grown
