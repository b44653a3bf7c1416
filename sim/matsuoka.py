"""Matsuoka neural oscillator networks (thesis Eqs. 5.1–5.3; Matsuoka 1985, 1987, 2011).

The model, for neurons i = 1 … N::

    τ  du_i/dt = −u_i − β v_i − Σ_j a_ij y_j + u0 + S_i
    τ′ dv_i/dt = −v_i + y_i
    y_i = max(0, u_i)

Sign convention: ``weights`` holds the inhibition strengths a_ij ≥ 0 and they
enter with a minus sign.  The thesis writes "+ Σ w_ij y_j" and quotes positive
values (w_ij = 2.2, 1.8 …) for its mutual-inhibition networks, i.e. its w_ij is
our −a_ij with a_ij = the quoted number; results.md stores a_ij the same way.
Row i, column j: how strongly neuron j inhibits neuron i.

Time constants are in seconds.  Everything here is a pure function of numpy
arrays.  ``_derivatives`` states the right-hand side; ``_rk4`` is classical RK4
over it for a batch of networks (one network is a batch of one: ``rk4_step``, ``simulate``), the
readable statement of the method; both read the parameters in one layout, ``KernelParams``.  The hot loops — the batch integrator
(``integrate_batch``, the CPG fit's inner loop) and ``NetworkStepper`` (a physics
control loop) — run the same RK4 compiled (``sim/matsuoka_kernel.py``), because a
numpy step over tiny networks costs ~25 array operations whatever their number;
tests/test_matsuoka.py and tests/test_matsuoka_kernel.py hold the two to 1e-12.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Sequence

import numpy as np

from pipeline.pattern import ContactPattern
from pipeline.settings import NON_NEGATIVE, POSITIVE, Interval, Matches, Relation, Settings, check

from . import matsuoka_kernel

Feedback = "np.ndarray | Callable[[float, np.ndarray], np.ndarray] | None"


def _is_inhibition_matrix(weights) -> bool:
    weights = np.asarray(weights)
    return weights.ndim == 2 and weights.shape[0] == weights.shape[1] and bool(
        np.all(np.isfinite(weights)) and np.all(weights >= 0))


@dataclass(frozen=True, eq=False)
class MatsuokaNetwork(Settings):
    """One network: shared τ, τ′, β, u0 and an N×N non-negative inhibition matrix."""

    tau: float
    tau_prime: float
    beta: float
    u0: float
    weights: np.ndarray
    neuron_fingers: tuple[str, ...] = field(default=())

    # Time constants in seconds; β the adaptation gain.
    CONSTRAINTS = {"tau": POSITIVE, "tau_prime": POSITIVE, "beta": NON_NEGATIVE, "u0": Interval(),
                   "weights": Matches("a square N×N matrix of finite, non-negative inhibition strengths a_ij "
                                      "(entering as −a_ij y_j)", _is_inhibition_matrix)}
    RELATIONS = (Relation(("neuron_fingers", "weights"), "one neuron_fingers name per neuron (or none)",
                          lambda fingers, weights: len(fingers) in (0, len(weights))),)

    def __post_init__(self):
        object.__setattr__(self, "weights", np.array(self.weights, dtype=float))
        for name in ("tau", "tau_prime", "beta", "u0"):
            value = getattr(self, name)
            object.__setattr__(self, name, float(value) if isinstance(value, (int, float, np.number)) else value)
        check(self)
        self.weights.setflags(write=False)
        fingers = tuple(str(f) for f in self.neuron_fingers) or tuple(f"n{i + 1}" for i in range(self.weights.shape[0]))
        object.__setattr__(self, "neuron_fingers", fingers)

    @property
    def n_neurons(self) -> int:
        return self.weights.shape[0]

    def __eq__(self, other):
        if not isinstance(other, MatsuokaNetwork):
            return NotImplemented
        return (self.tau, self.tau_prime, self.beta, self.u0, self.neuron_fingers) == (
            other.tau, other.tau_prime, other.beta, other.u0, other.neuron_fingers) and np.array_equal(
            self.weights, other.weights)

    __hash__ = None

    def kernel_params(self) -> "KernelParams":
        """The network as a batch of one in the kernels' layout."""
        return KernelParams.of(self.tau, self.tau_prime, self.beta, self.u0, self.weights)

    def time_scaled(self, factor: float) -> "MatsuokaNetwork":
        """The same network with τ and τ′ multiplied by ``factor``: every period scales by it exactly."""
        return MatsuokaNetwork(self.tau * factor, self.tau_prime * factor, self.beta, self.u0, self.weights,
                               self.neuron_fingers)

    def to_json(self) -> dict:
        """The network keys of ``cpg/<subject>_<condition>.json`` (results.md)."""
        return {"tau": self.tau, "tau_prime": self.tau_prime, "beta": self.beta, "u0": self.u0,
                "weights": [[float(w) for w in row] for row in self.weights],
                "neuron_fingers": list(self.neuron_fingers)}

    @classmethod
    def from_json(cls, data: dict) -> "MatsuokaNetwork":
        """Read the network back (extra keys such as period_s or pattern are ignored)."""
        missing = [k for k in ("tau", "tau_prime", "beta", "u0", "weights", "neuron_fingers") if k not in data]
        if missing:
            raise ValueError(f"missing network keys: {', '.join(missing)}")
        return cls(float(data["tau"]), float(data["tau_prime"]), float(data["beta"]), float(data["u0"]),
                   np.asarray(data["weights"], dtype=float), tuple(data["neuron_fingers"]))


def half_center(tau: float, tau_prime: float, beta: float, u0: float, inhibition: float,
                fingers: Sequence[str] = ("n1", "n2")) -> MatsuokaNetwork:
    """Two mutually inhibiting neurons (Matsuoka 2011's a = ``inhibition``)."""
    return MatsuokaNetwork(tau, tau_prime, beta, u0, inhibition * (1.0 - np.eye(2)), tuple(fingers))


def thesis_chapter6_network() -> MatsuokaNetwork:
    """Ch. 6, Fig. 6.1 / Table 6.2: N1, N2 in mutual inhibition, τ=1, τ′=9, u0=10, β=6, w=1.8."""
    return half_center(1.0, 9.0, 6.0, 10.0, 1.8, ("N1", "N2"))


# Fig. 5.1's wiring is not in the thesis text, only its parameters and the pattern it makes (Fig. 5.2).
# This one was reconstructed by scanning all 4096 off-diagonal 0/1 structures with the uniform weight:
# it comes closest to the Ch. 4 rules for both Ch. 5 parameter sets, from several starts alike,
# and still breaks one of them with the uniform weight (ring>index, sim.fingertip_rotation.thesis_chapter5_network).
# Row = inhibited neuron, column = inhibitor: a directed ring thumb → index → ring → thumb over the
# principal fingers, the middle finger inhibited by thumb and ring and itself inhibiting the ring.
CHAPTER5_STRUCTURE = np.array([[0, 0, 0, 1],   # thumb  ← ring
                               [1, 0, 0, 0],   # index  ← thumb
                               [1, 0, 0, 1],   # middle ← thumb, ring
                               [0, 1, 1, 0]],  # ring   ← index, middle
                              dtype=float)
FINGERS = ("thumb", "index", "middle", "ring")


def thesis_chapter5_network(tau: float = 0.3, tau_prime: float = 1.5, u0: float = 7.0, beta: float = 3.0,
                            weight: float = 2.2) -> MatsuokaNetwork:
    """Ch. 5's four-neuron CPG (Fig. 5.1/5.2 defaults; Table 5.1 is 0.9, 12.0, 7.0, 3.0, 2.3).

    Neurons N1–N4 are thumb, index, middle, ring; the wiring is reconstructed (see
    ``CHAPTER5_STRUCTURE``), every present connection with the thesis' single w_ij.
    """
    return MatsuokaNetwork(tau, tau_prime, beta, u0, weight * CHAPTER5_STRUCTURE, FINGERS)


def output(u):
    """Neuron output y = max(0, u) (Eq. 5.3)."""
    return np.maximum(u, 0.0)


# ---------------------------------------------------------------- kernel
class KernelParams(NamedTuple):
    """The one layout of the parameters that both kernels read (numpy ``_derivatives`` and the
    compiled ``matsuoka_kernel``): per network of a batch of P, (P,) u0, β, 1/τ, 1/τ′ and (P, N, N)
    weights, contiguous float64.  One network is a batch of one."""

    u0: np.ndarray
    beta: np.ndarray
    inv_tau: np.ndarray
    inv_tau_prime: np.ndarray
    weights: np.ndarray

    @classmethod
    def of(cls, tau, tau_prime, beta, u0, weights) -> "KernelParams":
        """From (P,) or scalar τ, τ′, β, u0 and (P, N, N) or (N, N) weights."""
        column = lambda a: np.ascontiguousarray(np.atleast_1d(np.asarray(a, dtype=float)))  # noqa: E731
        weights = np.asarray(weights, dtype=float)
        return cls(column(u0), column(beta), 1.0 / column(tau), 1.0 / column(tau_prime),
                   np.ascontiguousarray(weights if weights.ndim == 3 else weights[None]))

    def rows(self, index) -> "KernelParams":
        """The networks at ``index`` (an index array), in the same layout."""
        return KernelParams(*(a[index] for a in self))


def _derivatives(u, v, params: KernelParams, feedback):
    """du/dt, dv/dt for states (P, N) of the P networks of ``params`` (feedback (P, N) or (N,))."""
    y = np.maximum(u, 0.0)
    inhibition = np.einsum("pij,pj->pi", params.weights, y)
    du = (params.u0[:, None] - u - params.beta[:, None] * v - inhibition + feedback) * params.inv_tau[:, None]
    dv = (y - v) * params.inv_tau_prime[:, None]
    return du, dv


def _rk4(u, v, dt, params: KernelParams, feedback):
    """One classical RK4 step of size dt for states (P, N); feedback held constant over the step."""
    half = 0.5 * dt
    k1u, k1v = _derivatives(u, v, params, feedback)
    k2u, k2v = _derivatives(u + half * k1u, v + half * k1v, params, feedback)
    k3u, k3v = _derivatives(u + half * k2u, v + half * k2v, params, feedback)
    k4u, k4v = _derivatives(u + dt * k3u, v + dt * k3v, params, feedback)
    sixth = dt / 6.0
    return (u + sixth * (k1u + 2.0 * (k2u + k3u) + k4u),
            v + sixth * (k1v + 2.0 * (k2v + k3v) + k4v))


def derivatives(network: MatsuokaNetwork, u, v, feedback=None):
    """Right-hand side (du/dt, dv/dt) of one network at state (u, v) — e.g. for scipy solve_ivp."""
    u = np.asarray(u, dtype=float)
    s = np.zeros_like(u) if feedback is None else np.asarray(feedback, dtype=float)
    du, dv = _derivatives(u[None], np.asarray(v, dtype=float)[None], network.kernel_params(), s)
    return du[0], dv[0]


def rk4_step(network: MatsuokaNetwork, u, v, dt: float, feedback=None):
    """Advance one network by one RK4 step; the feedback S_i is held constant over the step.

    Meant for closed-loop use inside a physics loop: read the sensors, compute S,
    call this, read ``output(u)`` and ``motion_triggers``.
    """
    u = np.asarray(u, dtype=float)
    s = np.zeros_like(u) if feedback is None else np.broadcast_to(np.asarray(feedback, dtype=float), u.shape)
    u, v = _rk4(u[None], np.asarray(v, dtype=float)[None], float(dt), network.kernel_params(), s)
    return u[0], v[0]


class NetworkStepper:
    """One network's state (u, v) advanced by RK4 steps, fast enough for a physics control loop.

    Built once per network (``NetworkStepper(network, u, v)``); ``step(dt, feedback) -> y``
    advances by one classical RK4 step with S held over it, as ``rk4_step`` does, and
    returns the outputs y = max(0, u).  ``u`` and ``v`` are the current state (copies).

    The step is the compiled kernel's (``matsuoka_kernel.step``) on state arrays kept
    in place: a numpy RK4 step of one tiny network costs ~25 array operations (~45 µs),
    the compiled one a few microseconds, most of it the call itself.
    """

    def __init__(self, network: MatsuokaNetwork, u=None, v=None):
        n = network.n_neurons
        self._u = np.array(default_initial_u(network) if u is None else u, dtype=float).reshape(n)
        self._v = np.zeros(n) if v is None else np.array(v, dtype=float).reshape(n)
        self._params = network.kernel_params()
        self._zero, self._work = np.zeros(n), np.empty((10, n))

    @property
    def u(self) -> np.ndarray:
        return self._u.copy()

    @property
    def v(self) -> np.ndarray:
        return self._v.copy()

    def step(self, dt: float, feedback=None) -> np.ndarray:
        """Advance by one RK4 step of size dt with the feedback S (None: 0) held over it; return y."""
        s = self._zero if feedback is None else np.ascontiguousarray(feedback, dtype=float)
        matsuoka_kernel.step(self._u, self._v, float(dt), *self._params, 0, s, self._work)
        return np.maximum(self._u, 0.0)


def default_initial_u(network: MatsuokaNetwork) -> np.ndarray:
    """A generic, deterministic start: neuron 1 most excited, the rest graded down to 0.

    Symmetric starts (all u equal) sit on an unstable synchronous solution, so
    the start must break the symmetry.
    """
    return graded_start(network.u0, network.n_neurons)


def graded_start(u0, n: int) -> np.ndarray:
    """``default_initial_u`` of networks with tonic input(s) ``u0`` (a scalar or (P,)): (n,) or (P, n)."""
    u0 = np.asarray(u0, dtype=float)
    if n == 1:
        return u0[..., None]
    return np.abs(u0)[..., None] * np.linspace(0.5, 0.0, n, endpoint=False)


def motion_triggers(y_previous, y_now):
    """(contact_command, return_command) per neuron (Ch. 5.2.2).

    A contact command where the output rises above 0 (y was 0, is > 0), a return
    command where it falls back to 0 (y was > 0, is 0).
    """
    before = np.asarray(y_previous) > 0
    now = np.asarray(y_now) > 0
    return now & ~before, before & ~now


# ---------------------------------------------------------------- single network in time
@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray  # (steps + 1,) seconds
    u: np.ndarray  # (steps + 1, N)
    v: np.ndarray
    y: np.ndarray


def simulate(network: MatsuokaNetwork, duration_s: float, dt: float, initial_u=None, feedback=None,
             initial_v=None) -> Trajectory:
    """Integrate one network with fixed-step RK4 from t = 0 to ``duration_s``.

    ``feedback``: None, an array (steps × N or steps + 1 × N; row k used over step k),
    or a callable ``feedback(t, y) -> S`` evaluated at the start of every step.
    """
    n_steps = int(round(duration_s / dt))
    if n_steps < 1:
        raise ValueError(f"duration_s={duration_s} is shorter than one step dt={dt}")
    n = network.n_neurons
    u = default_initial_u(network) if initial_u is None else np.array(initial_u, dtype=float)
    v = np.zeros(n) if initial_v is None else np.array(initial_v, dtype=float)
    if isinstance(feedback, np.ndarray) or (feedback is not None and not callable(feedback)):
        table = np.asarray(feedback, dtype=float)
        if table.ndim != 2 or table.shape[0] < n_steps or table.shape[1] != n:
            raise ValueError(f"feedback array must be ({n_steps}, {n}) (time × neurons), got {table.shape}")
        feedback_at = lambda k, t, y: table[k]  # noqa: E731
    elif callable(feedback):
        feedback_at = lambda k, t, y: feedback(t, y)  # noqa: E731
    else:
        zero = np.zeros(n)
        feedback_at = lambda k, t, y: zero  # noqa: E731
    params = network.kernel_params()
    us = np.empty((n_steps + 1, n))
    vs = np.empty((n_steps + 1, n))
    us[0], vs[0] = u, v
    for k in range(n_steps):
        s = np.broadcast_to(np.asarray(feedback_at(k, k * dt, output(u)), dtype=float), (n,))
        u, v = (a[0] for a in _rk4(u[None], v[None], dt, params, s))
        us[k + 1], vs[k + 1] = u, v
    return Trajectory(np.arange(n_steps + 1) * dt, us, vs, output(us))


# ---------------------------------------------------------------- many networks at once
@dataclass(frozen=True)
class NetworkBatch:
    """P networks of the same size as parameter arrays: (P,) scalars and (P, N, N) weights."""

    tau: np.ndarray
    tau_prime: np.ndarray
    beta: np.ndarray
    u0: np.ndarray
    weights: np.ndarray
    neuron_fingers: tuple[str, ...]

    @classmethod
    def of(cls, networks: Sequence[MatsuokaNetwork]) -> "NetworkBatch":
        if not networks:
            raise ValueError("empty batch")
        fingers = networks[0].neuron_fingers
        return cls(np.array([n.tau for n in networks]), np.array([n.tau_prime for n in networks]),
                   np.array([n.beta for n in networks]), np.array([n.u0 for n in networks]),
                   np.stack([n.weights for n in networks]), fingers)

    @property
    def size(self) -> int:
        return self.tau.shape[0]

    def network(self, index: int) -> MatsuokaNetwork:
        return MatsuokaNetwork(float(self.tau[index]), float(self.tau_prime[index]), float(self.beta[index]),
                               float(self.u0[index]), self.weights[index], self.neuron_fingers)

    def kernel_params(self) -> KernelParams:
        return KernelParams.of(self.tau, self.tau_prime, self.beta, self.u0, self.weights)

    def repeated(self, times: int) -> "NetworkBatch":
        """The batch stacked ``times`` over (network p of copy k at index k·P + p), e.g. for several starts."""
        tile = lambda a: np.concatenate([a] * times)  # noqa: E731
        return NetworkBatch(tile(self.tau), tile(self.tau_prime), tile(self.beta), tile(self.u0),
                            tile(self.weights), self.neuron_fingers)


@dataclass(frozen=True)
class SteadyOscillation:
    """Per network of a batch: the steady oscillation's period and pattern (NaN / None where none)."""

    period_s: np.ndarray  # (P,) mean of the last cycles of the reference neuron
    period_spread: np.ndarray  # (P,) (max − min) / mean of those cycle durations
    duty: np.ndarray  # (P, N) fraction of the last cycle with y > 0
    patterns: list  # P × ContactPattern | None, cut at the reference neuron's onset
    steady: np.ndarray  # (P,) bool: periodic to within tolerance
    final_u: np.ndarray  # (P, N)
    final_v: np.ndarray


def integrate_batch(batch: NetworkBatch, duration_s: float, dt: float, record_s: float | None = None,
                    initial_u=None, initial_v=None, reference: int = 0, cycles_averaged: int = 4,
                    steady_tolerance: float = 1e-3) -> SteadyOscillation:
    """Integrate all networks with fixed-step RK4 and measure their steady oscillation.

    The last ``record_s`` seconds (default: the second half) are searched for
    zero crossings of every u_i (the touch onsets/offsets, y rising above / falling
    to 0).  Crossing times are located inside the step by cubic Hermite
    interpolation on u and du/dt (O(dt⁴), so the period is as accurate as RK4).
    The period is the mean of the last ``cycles_averaged`` cycles of neuron
    ``reference``; the pattern is the last full cycle cut at its onset (the
    convention of the human typical patterns, thumb first).  ``steady`` is
    False when cycle durations vary by more than ``steady_tolerance`` or the
    last two cycles' patterns differ by more than 10 × ``steady_tolerance``.

    ``initial_u`` / ``initial_v``: (N,) or (P, N); default ``default_initial_u``.
    """
    p, n = batch.size, batch.weights.shape[-1]
    n_steps = int(round(duration_s / dt))
    record_steps = n_steps // 2 if record_s is None else min(n_steps, int(round(record_s / dt)))
    if initial_u is None:
        initial_u = graded_start(batch.u0, n)
    u = np.array(np.broadcast_to(np.asarray(initial_u, dtype=float), (p, n)))
    v = np.zeros((p, n)) if initial_v is None else np.array(np.broadcast_to(np.asarray(initial_v, float), (p, n)))
    # The compiled kernel steps every network in place and keeps the steps (of the recorded
    # stretch) in which some u_i changes sign, with the states at both ends.
    events = matsuoka_kernel.rk4_steps_recording(
        u, v, float(dt), n_steps, n_steps - record_steps, *batch.kernel_params())
    crossings = _crossing_times(events, batch, dt, n)
    return _steady_oscillation(crossings, u, v, p, n, batch.neuron_fingers, reference, cycles_averaged,
                               steady_tolerance)


def _crossing_times(events, batch, dt, n):
    """Per (network, neuron): sorted arrays of (time, +1 onset / −1 offset).

    ``events``: (step, row, u_left, v_left, u_right, v_right) arrays, one entry per step and
    network in which some u_i changed sign, as ``matsuoka_kernel.rk4_steps_recording`` returns them.
    """
    per = {}
    steps, rows, u0_, v0_, u1_, v1_ = events
    if not len(steps):
        return per
    params = batch.kernel_params().rows(rows)
    zero = np.zeros_like(u0_)
    du0, _ = _derivatives(u0_, v0_, params, zero)
    du1, _ = _derivatives(u1_, v1_, params, zero)
    hit_rows, hit_neurons = np.nonzero((u0_ > 0) != (u1_ > 0))
    a, b = u0_[hit_rows, hit_neurons], u1_[hit_rows, hit_neurons]
    da, db = du0[hit_rows, hit_neurons] * dt, du1[hit_rows, hit_neurons] * dt
    s = _hermite_root(a, b, da, db)
    times = (steps[hit_rows] + s) * dt
    signs = np.where(b > 0, 1, -1)
    networks = rows[hit_rows]
    order = np.lexsort((times, hit_neurons, networks))
    networks, hit_neurons = networks[order], hit_neurons[order]
    times, signs = times[order].tolist(), signs[order].tolist()
    # One list per (network, neuron), cut from the sorted events where the pair changes.
    cuts = [0, *(np.flatnonzero((np.diff(networks) != 0) | (np.diff(hit_neurons) != 0)) + 1).tolist(), len(times)]
    for first, end in zip(cuts[:-1], cuts[1:]):
        per[(int(networks[first]), int(hit_neurons[first]))] = list(zip(times[first:end], signs[first:end]))
    return per


def _hermite_root(a, b, da, db, iterations: int = 6):
    """Root in [0, 1] of the cubic Hermite interpolant with values a, b and (scaled) slopes da, db."""
    s = a / (a - b)  # secant start
    for _ in range(iterations):
        h00, h10, h01, h11 = (2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2)
        value = h00 * a + h10 * da + h01 * b + h11 * db
        slope = (6 * s**2 - 6 * s) * a + (3 * s**2 - 4 * s + 1) * da + (-6 * s**2 + 6 * s) * b + (3 * s**2 - 2 * s) * db
        step = np.where(np.abs(slope) > 1e-300, value / np.where(slope == 0, 1.0, slope), 0.0)
        s = np.clip(s - step, 0.0, 1.0)
    return s


def _steady_oscillation(crossings, u, v, p, n, fingers, reference, cycles_averaged, tolerance):
    period = np.full(p, np.nan)
    spread = np.full(p, np.nan)
    duty = np.full((p, n), np.nan)
    steady = np.zeros(p, dtype=bool)
    patterns: list = [None] * p
    for net in range(p):
        ref = crossings.get((net, reference), [])
        onsets = np.array([t for t, sign in ref if sign > 0])
        if onsets.size < 3:
            continue
        durations = np.diff(onsets)[-cycles_averaged:]
        period[net] = durations.mean()
        spread[net] = (durations.max() - durations.min()) / durations.mean()
        last = _cycle_pattern(crossings, net, n, fingers, onsets[-2], onsets[-1], u[net])
        previous = _cycle_pattern(crossings, net, n, fingers, onsets[-3], onsets[-2], u[net])
        patterns[net] = last
        duty[net] = [last.duty_factor(f) for f in fingers]
        steady[net] = spread[net] <= tolerance and _interval_mismatch(last, previous) <= 10 * tolerance
    return SteadyOscillation(period, spread, duty, patterns, steady, u, v)


def _cycle_pattern(crossings, net, n, fingers, start, end, u_final) -> ContactPattern:
    """Touch intervals (y > 0) of every neuron within [start, end), as phases."""
    length = end - start
    intervals = {}
    for neuron in range(n):
        events = crossings.get((net, neuron), [])
        before = [sign for t, sign in events if t <= start]
        if before:
            on = before[-1] > 0
        elif events:
            on = events[0][1] < 0  # first recorded event is an offset: it was on
        else:
            on = bool(u_final[neuron] > 0)
        spans, opened = [], (0.0 if on else None)
        for t, sign in events:
            if not start < t < end:
                continue
            phase = min(max((t - start) / length, 0.0), 1.0)
            if sign > 0 and opened is None:
                opened = phase
            elif sign < 0 and opened is not None:
                spans.append((opened, phase))
                opened = None
        if opened is not None:
            spans.append((opened, 1.0))
        intervals[fingers[neuron]] = tuple((round(float(a), 6), round(float(b), 6)) for a, b in spans if b > a)
    return ContactPattern(intervals, float(length), 1, tuple(fingers))


def _interval_mismatch(a: ContactPattern, b: ContactPattern) -> float:
    """Exact measure of the phase set where two patterns differ, summed over fingers."""
    total = 0.0
    for finger in a.fingers:
        edges = sorted({0.0, 1.0, *[x for s in a.intervals.get(finger, ()) + b.intervals.get(finger, ()) for x in s]})
        for lo, hi in zip(edges[:-1], edges[1:]):
            mid = 0.5 * (lo + hi)
            in_a = any(on <= mid < off for on, off in a.intervals.get(finger, ()))
            in_b = any(on <= mid < off for on, off in b.intervals.get(finger, ()))
            total += (hi - lo) * (in_a != in_b)
    return total
