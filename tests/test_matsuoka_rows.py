"""A network's numbers from the batch integrator do not depend on its batch (issue 28).

``matsuoka_kernel.rk4_steps_recording`` lays a batch out networks innermost so that several
networks share a vector instruction; it must still give each network exactly (bitwise) the
numbers of ``matsuoka_kernel.step`` applied to that network alone, whatever else is in the
batch and wherever it sits (vector body or remainder).  The fit then writes the same bytes as
with a kernel that steps one network after the other.

References: ``matsuoka_kernel.step`` (the scalar step ``NetworkStepper`` uses), a Python loop
recording the sign changes; the scalar recording loop the kernel had before (``_ONE_AFTER_THE_OTHER``).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from numba import njit

from pipeline.demo_rotate import FINGERS, PATTERNS, pattern_of
from sim import cpg_fit, matsuoka, matsuoka_kernel
from sim.matsuoka import NetworkBatch, integrate_batch


def _batch(p: int, n: int, seed: int, lowest_weight: float = 0.0) -> NetworkBatch:
    """Random networks; a negative ``lowest_weight`` (excitation) makes some of them blow up."""
    rng = np.random.default_rng(seed)
    return NetworkBatch(rng.uniform(0.2, 2.0, p), rng.uniform(0.5, 12.0, p), rng.uniform(0.0, 6.0, p),
                        rng.uniform(-1.0, 3.0, p), rng.uniform(lowest_weight, 5.0, (p, n, n)),
                        tuple(f"f{i}" for i in range(n)))


def _stepped_one_by_one(u, v, dt, n_steps, first, params):
    """The reference: ``step`` per network and step, and the recorded steps found in Python."""
    p, n = u.shape
    zero, work = np.zeros(n), np.empty((10, n))
    recorded = []
    for k in range(n_steps):
        for row in range(p):
            left_u, left_v = u[row].copy(), v[row].copy()
            matsuoka_kernel.step(u[row], v[row], dt, *params, row, zero, work)
            if k >= first and ((left_u > 0) != (u[row] > 0)).any():
                recorded.append((k, row, left_u, left_v, u[row].copy(), v[row].copy()))
    return recorded


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("p, n, lowest_weight", [(1, 4, 0.0), (3, 2, 0.0), (17, 4, 0.0), (13, 7, 0.0),
                                                 (9, 3, -10.0)])
def test_recording_kernel_gives_every_network_the_bits_of_step(p, n, lowest_weight):
    batch = _batch(p, n, seed=p + n, lowest_weight=lowest_weight)
    rng = np.random.default_rng(p)
    u, v = rng.uniform(-1, 1, (p, n)), rng.uniform(0, 1, (p, n))
    u_ref, v_ref = u.copy(), v.copy()
    expected = _stepped_one_by_one(u_ref, v_ref, 0.1, 500, 200, batch.kernel_params())
    steps, rows, u_left, v_left, u_right, v_right = matsuoka_kernel.rk4_steps_recording(
        u, v, 0.1, 500, 200, *batch.kernel_params())
    assert _same_bits(u, u_ref) and _same_bits(v, v_ref)  # NaN and inf (diverged networks) included
    assert list(zip(steps.tolist(), rows.tolist())) == [(k, row) for k, row, *_ in expected]
    for column, states in zip(range(2, 6), (u_left, v_left, u_right, v_right)):
        assert _same_bits(states, np.array([e[column] for e in expected]).reshape(states.shape))
    assert expected  # something changed sign: the recorded states are compared too
    if lowest_weight < 0:
        assert np.isnan(u).any() and np.isfinite(u).any()  # some networks blew up, some did not


def test_a_network_integrates_to_the_same_bits_alone_or_in_any_batch():
    batch = _batch(67, 4, seed=2)
    together = integrate_batch(batch, 150.0, 0.1, record_s=50.0)
    assert np.isfinite(together.period_s).sum() > 10
    for index in (0, 5, 31, 64, 66):  # vector body and remainder positions alike
        alone = integrate_batch(NetworkBatch.of([batch.network(index)]), 150.0, 0.1, record_s=50.0)
        for name in ("period_s", "period_spread", "duty", "steady", "final_u", "final_v"):
            assert _same_bits(getattr(alone, name)[0], getattr(together, name)[index]), name
        assert alone.patterns[0] == together.patterns[index]


@njit(cache=False)
def _one_after_the_other(u, v, dt, n_steps, first_recorded, u0, beta, inv_tau, inv_tau_prime, weights):
    """The recording loop as it was before the networks-innermost layout: ``step`` per network."""
    p, n = u.shape
    work, zero = np.empty((10, n)), np.zeros(n)
    count, capacity = 0, 64
    steps, rows, states = np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty((capacity, 4, n))
    left_u, left_v = np.empty(n), np.empty(n)
    for k in range(n_steps):
        for row in range(p):
            left_u[:] = u[row]
            left_v[:] = v[row]
            matsuoka_kernel.step(u[row], v[row], dt, u0, beta, inv_tau, inv_tau_prime, weights, row, zero, work)
            if k >= first_recorded and ((left_u > 0.0) != (u[row] > 0.0)).any():
                if count == capacity:
                    capacity *= 2
                    steps = matsuoka_kernel._grown(steps, capacity)
                    rows = matsuoka_kernel._grown(rows, capacity)
                    states = matsuoka_kernel._grown(states, capacity)
                steps[count], rows[count] = k, row
                states[count, 0], states[count, 1], states[count, 2], states[count, 3] = left_u, left_v, u[row], v[row]
                count += 1
    return steps[:count], rows[:count], states[:count, 0], states[:count, 1], states[:count, 2], states[:count, 3]


def test_a_fit_writes_the_same_bytes_as_with_one_network_after_the_other(monkeypatch):
    settings = cpg_fit.FitSettings(population=8, generations=6, initial_samples=40, check_starts=3)
    human = pattern_of(PATTERNS["A"])

    def written():
        result = cpg_fit.fit_network(human, 0.8, FINGERS, settings)
        return json.dumps(cpg_fit.fit_json(result, human, settings), indent=2, sort_keys=True)

    ours = written()
    monkeypatch.setattr(matsuoka.matsuoka_kernel, "rk4_steps_recording", _one_after_the_other)
    assert written() == ours
