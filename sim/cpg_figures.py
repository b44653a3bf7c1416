"""Figure of a fitted network, as thesis Fig. 5.2: neural outputs over a few cycles, and the
generated contact pattern against the human one."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.pattern import ContactPattern  # noqa: E402
from pipeline.stage import figure_png  # noqa: E402

from .matsuoka import MatsuokaNetwork, NetworkBatch, integrate_batch, simulate  # noqa: E402

TRANSIENT_TAU = 150.0  # settle this long (units of τ) before showing the outputs
STEPS_PER_TAU = 20


def steady_outputs(network: MatsuokaNetwork, cycles: int):
    """(t from the reference neuron's onset, y) over ``cycles`` steady cycles, and the period."""
    dt = network.tau / STEPS_PER_TAU
    oscillation = integrate_batch(NetworkBatch.of([network]), TRANSIENT_TAU * network.tau, dt)
    period = float(oscillation.period_s[0])
    trajectory = simulate(network, (cycles + 1.5) * period, dt, initial_u=oscillation.final_u[0],
                          initial_v=oscillation.final_v[0])
    u_ref = trajectory.u[:, 0]
    first_onset = int(np.flatnonzero((u_ref[:-1] <= 0) & (u_ref[1:] > 0))[0]) + 1
    last = first_onset + int(round(cycles * period / dt))
    return trajectory.t[first_onset:last] - trajectory.t[first_onset], trajectory.y[first_onset:last], period


def fit_figure(network: MatsuokaNetwork, generated: ContactPattern, human: ContactPattern, cycles: int,
               title: str) -> bytes:
    t, y, period = steady_outputs(network, cycles)
    fingers = network.neuron_fingers
    fig = Figure(figsize=(7.5, 6.0))
    top, bottom = fig.subplots(2, 1, gridspec_kw={"height_ratios": [3, 2]})
    for i, finger in enumerate(fingers):
        top.plot(t, y[:, i], lw=1.2, label=finger)
    top.set_xlabel("time from the thumb touch onset [s]" if fingers[0] == "thumb" else "time [s]")
    top.set_ylabel("neural output y")
    top.legend(loc="upper right", ncol=len(fingers), fontsize=8)
    top.set_title(f"{title}: fitted Matsuoka network (τ={network.tau:.3g} s, τ′={network.tau_prime:.3g} s, "
                  f"β={network.beta:.3g}, u0={network.u0:.3g}), period {period:.3f} s", fontsize=9)
    phase = np.arange(1001) / 1000.0
    for row, finger in enumerate(fingers):
        base = (len(fingers) - 1 - row) * 1.0
        for pattern, low, colour, label in ((human, 0.5, "0.55", "human"), (generated, 0.1, "tab:blue", "network")):
            touching = np.append(pattern.mask(finger, 1000), False)
            bottom.fill_between(phase, base + low, base + low + 0.4, where=touching, step="post", color=colour,
                                label=label if row == 0 else None)
    bottom.set_yticks([(len(fingers) - 1 - r) + 0.5 for r in range(len(fingers))], fingers)
    bottom.set_xlim(0, 1)
    bottom.set_xlabel("phase of the cycle")
    bottom.legend(loc="upper right", fontsize=8, ncol=2)
    bottom.set_title("contact pattern in one cycle (touch = y > 0)", fontsize=9)
    fig.tight_layout()
    return figure_png(fig, dpi=110)
