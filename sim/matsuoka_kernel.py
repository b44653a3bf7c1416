"""The compiled RK4 kernel of the Matsuoka equations (Eqs. 5.1–5.3), for batches of networks.

``sim/matsuoka.py`` states the equations (``_derivatives``, numpy) and owns the API; this
module is the same right-hand side written as scalar loops and compiled with numba, because
the networks are tiny (N ≤ 8): a numpy step over a (P, N) batch costs some 25 array
operations of a few microseconds each whatever P is, while the compiled step costs what the
arithmetic costs.  ``_derivatives`` stays the reference the tests compare this kernel with.

``step`` / ``rk4_steps`` advance one network after the other (a control loop's one network);
``rk4_steps_recording`` (the fit's and ``integrate_batch``'s loop) lays a batch out networks
innermost, so that the compiler runs several networks per vector instruction (several times
fewer CPU seconds per network step than one network after the other).  Its numbers are ``step``'s bits:
the same operations in the same order per network, no fused multiply-add, nothing summed
across networks, so a network's result does not depend on what else is in its batch.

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
def _rhs_across(u, v, u0, beta, inv_tau, inv_tau_prime, weights, du, dv, inhibition):
    """``_rhs`` of every network of a batch at once, networks innermost: u, v, du, dv (N, P),
    weights (N, N, P), u0 … (P,), ``inhibition`` (P,) scratch.

    Per network, the same floating-point operations in the same order as ``_rhs`` with zero
    feedback (a term skipped where u_j <= 0 is kept as a select, the "+ 0.0" of the feedback
    stays): the same bits, while the compiler can run several networks per vector instruction.
    """
    n, p = u.shape
    for i in range(n):
        for r in range(p):
            inhibition[r] = 0.0
        for j in range(n):
            for r in range(p):
                x = u[j, r]
                inhibition[r] = inhibition[r] + weights[i, j, r] * x if x > 0.0 else inhibition[r]
        for r in range(p):
            x = u[i, r]
            y = x if x > 0.0 else 0.0
            du[i, r] = (u0[r] - x - beta[r] * v[i, r] - inhibition[r] + 0.0) * inv_tau[r]
            dv[i, r] = (y - v[i, r]) * inv_tau_prime[r]


@njit(cache=True, nogil=True)
def _ahead(u, v, scale, ku, kv, pu, pv):
    """pu, pv = u + scale·ku, v + scale·kv (all (N, P))."""
    n, p = u.shape
    for i in range(n):
        for r in range(p):
            pu[i, r] = u[i, r] + scale * ku[i, r]
            pv[i, r] = v[i, r] + scale * kv[i, r]


@njit(cache=True, nogil=True)
def rk4_steps_recording(u, v, dt, n_steps, first_recorded, u0, beta, inv_tau, inv_tau_prime, weights):
    """``rk4_steps`` without feedback, recording every step from ``first_recorded`` on in which
    some u_i of a network changes sign (the touch onsets and offsets).

    Returns (step, row, u_left, v_left, u_right, v_right): per recorded (step, network), the step
    index of the left end and the states at both ends, for locating the crossings inside the step;
    in the order of (step, network).  u, v (P, N) are advanced in place.

    Each network's numbers are those of ``step`` (the same operations in the same order, so the
    same bits, whatever else is in the batch); the networks are laid out innermost ((N, P) states)
    so that one vector instruction advances several of them.
    """
    p, n = u.shape
    cu, cv = np.ascontiguousarray(u.T), np.ascontiguousarray(v.T)  # current state, (N, P)
    nu, nv = np.empty((n, p)), np.empty((n, p))  # the next one
    w = np.empty((n, n, p))
    for r in range(p):
        for i in range(n):
            for j in range(n):
                w[i, j, r] = weights[r, i, j]
    k1u, k1v, k2u, k2v = np.empty((n, p)), np.empty((n, p)), np.empty((n, p)), np.empty((n, p))
    k3u, k3v, k4u, k4v = np.empty((n, p)), np.empty((n, p)), np.empty((n, p)), np.empty((n, p))
    pu, pv, scratch = np.empty((n, p)), np.empty((n, p)), np.empty(p)
    half, sixth = 0.5 * dt, dt / 6.0
    capacity = 1024
    steps = np.empty(capacity, np.int64)
    rows = np.empty(capacity, np.int64)
    states = np.empty((capacity, 4, n))
    count = 0
    for k in range(n_steps):
        _rhs_across(cu, cv, u0, beta, inv_tau, inv_tau_prime, w, k1u, k1v, scratch)
        _ahead(cu, cv, half, k1u, k1v, pu, pv)
        _rhs_across(pu, pv, u0, beta, inv_tau, inv_tau_prime, w, k2u, k2v, scratch)
        _ahead(cu, cv, half, k2u, k2v, pu, pv)
        _rhs_across(pu, pv, u0, beta, inv_tau, inv_tau_prime, w, k3u, k3v, scratch)
        _ahead(cu, cv, dt, k3u, k3v, pu, pv)
        _rhs_across(pu, pv, u0, beta, inv_tau, inv_tau_prime, w, k4u, k4v, scratch)
        for i in range(n):
            for r in range(p):
                nu[i, r] = cu[i, r] + sixth * (k1u[i, r] + 2.0 * (k2u[i, r] + k3u[i, r]) + k4u[i, r])
                nv[i, r] = cv[i, r] + sixth * (k1v[i, r] + 2.0 * (k2v[i, r] + k3v[i, r]) + k4v[i, r])
        if k >= first_recorded:
            for r in range(p):
                crossed = False
                for i in range(n):
                    if (cu[i, r] > 0.0) != (nu[i, r] > 0.0):
                        crossed = True
                        break
                if crossed:
                    if count == capacity:
                        capacity *= 2
                        steps = _grown(steps, capacity)
                        rows = _grown(rows, capacity)
                        states = _grown(states, capacity)
                    steps[count], rows[count] = k, r
                    for i in range(n):
                        states[count, 0, i], states[count, 1, i] = cu[i, r], cv[i, r]
                        states[count, 2, i], states[count, 3, i] = nu[i, r], nv[i, r]
                    count += 1
        cu, nu = nu, cu
        cv, nv = nv, cv
    u[:] = cu.T
    v[:] = cv.T
    return (steps[:count], rows[:count], states[:count, 0], states[:count, 1], states[:count, 2],
            states[:count, 3])


@njit(cache=True)
def _grown(array, capacity):
    grown = np.empty((capacity,) + array.shape[1:], array.dtype)
    grown[:array.shape[0]] = array
    return grown
