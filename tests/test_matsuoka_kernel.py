"""The compiled batch kernel (sim/matsuoka_kernel.py) against the numpy RK4 of sim/matsuoka.py.

The numpy ``_rk4`` over ``_derivatives`` is the readable statement of the method; the compiled
kernel must give the same steps to rounding, and record exactly the steps in which a numpy
loop over the same states sees a sign change.
"""
from __future__ import annotations

import numpy as np
import pytest

from sim import matsuoka_kernel
from sim.matsuoka import NetworkBatch, _rk4, integrate_batch, thesis_chapter6_network


def _random_batch(p: int, n: int, seed: int) -> NetworkBatch:
    rng = np.random.default_rng(seed)
    return NetworkBatch(rng.uniform(0.2, 2.0, p), rng.uniform(0.5, 12.0, p), rng.uniform(0.5, 6.0, p),
                        rng.uniform(0.5, 3.0, p), rng.uniform(0.0, 4.0, (p, n, n)), tuple(f"f{i}" for i in range(n)))


@pytest.mark.parametrize("n", [2, 4, 7])
def test_compiled_steps_equal_numpy_rk4_with_feedback(n):
    batch = _random_batch(16, n, seed=n)
    rng = np.random.default_rng(1)
    u, v = rng.uniform(-1, 1, (16, n)), rng.uniform(0, 1, (16, n))
    feedback = rng.normal(0, 0.5, (16, n))
    u_ref, v_ref = u.copy(), v.copy()
    for _ in range(400):
        u_ref, v_ref = _rk4(u_ref, v_ref, 0.02, batch.kernel_params(), feedback)
    u_new, v_new = u.copy(), v.copy()
    matsuoka_kernel.rk4_steps(u_new, v_new, 0.02, 400, *batch.kernel_params(),
                              feedback)
    assert np.abs(u_new - u_ref).max() < 1e-12 and np.abs(v_new - v_ref).max() < 1e-12
    assert np.abs(u_ref).max() > 0.1  # the states moved: the comparison is not between two zeros


def test_recorded_steps_are_exactly_the_sign_changes_numpy_sees():
    batch = _random_batch(12, 4, seed=3)
    u = np.tile(np.linspace(0.5, 0.0, 4, endpoint=False), (12, 1)) * batch.u0[:, None]
    v = np.zeros_like(u)
    dt, n_steps, first = 0.05, 1200, 500
    expected, u_ref, v_ref = [], u.copy(), v.copy()
    for k in range(n_steps):
        u_next, v_next = _rk4(u_ref, v_ref, dt, batch.kernel_params(), np.zeros_like(u_ref))
        if k >= first:
            for row in np.flatnonzero(((u_ref > 0) != (u_next > 0)).any(axis=1)):
                expected.append((k, row))
        u_ref, v_ref = u_next, v_next
    steps, rows, u_left, _, u_right, _ = matsuoka_kernel.rk4_steps_recording(
        u, v, dt, n_steps, first, *batch.kernel_params())
    assert len(expected) > 50  # the networks oscillate: there is something to record
    assert list(zip(steps.tolist(), rows.tolist())) == expected
    assert ((u_left > 0) != (u_right > 0)).any(axis=1).all()
    assert np.abs(u - u_ref).max() < 1e-12


def test_recording_grows_past_its_first_capacity():
    # Many networks over a long horizon: far more than the kernel's initial 1024 recorded steps.
    network = thesis_chapter6_network()
    batch = NetworkBatch.of([network] * 40)
    run = integrate_batch(batch, 200.0, 0.01, record_s=190.0)
    assert np.allclose(run.period_s, run.period_s[0], rtol=0, atol=1e-12)
    assert 9.0 < run.period_s[0] < 10.5  # the Ch. 6 network's ~9.8 s period (tests/test_matsuoka.py)
