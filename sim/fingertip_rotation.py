"""The Ch. 5.3 rotation experiment on the fingertip rig (``sim.fingertip_model``): drivers, closed loop, metrics.

- ``CpgDriver`` (a Matsuoka network, optionally with the force feedback of
  Eq. 5.4) and ``PatternDriver`` (a fixed phase pattern, e.g. a demo subject's
  typical pattern replayed by rule) produce each finger's neural output; the
  rises and falls of that output are the motion triggers.
- ``simulate_rotation(driver, duration_s, …) -> Episode`` runs the closed loop
  in dm_control: sensors → feedback → CPG → triggers → motions → forces → physics.
  It is a ``ClosedLoop`` (the run that can stop, be copied and go on) run to the end;
  ``simulate_branches`` gives the runs that differ only in their push, their common
  start simulated once, to the same bits.
- ``rotation_metrics(episode)`` gives the metrics.json keys of results.md but ``realtime_factor``,
  a wall-clock measurement kept apart (``timing``).
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.pattern import ContactPattern

from . import physics_util

import mujoco  # noqa: E402  (after physics_util, which chooses the GL backend)
from .fingertip_model import FINGERS, ControlGains, FeedbackLaw, FingertipPhysics, FingertipTask, ModelSpec  # noqa: E402
from . import matsuoka, physics_clock  # noqa: E402
from .matsuoka import MatsuokaNetwork, NetworkBatch, NetworkStepper, integrate_batch, motion_triggers, output  # noqa: E402

# The thesis' Ch. 5 constants (τ, τ′, u0, β, w): Fig. 5.2 and Table 5.1 (the Sec. 5.3 simulation).
THESIS_CH5_CONSTANTS = {"5.2": (0.3, 1.5, 7.0, 3.0, 2.2), "5.1": (0.9, 12.0, 7.0, 3.0, 2.3)}


def thesis_chapter5_network(table: str = "5.1") -> MatsuokaNetwork:
    """The thesis' Ch. 5 network with the constants of Fig. 5.2 or Table 5.1.

    The wiring is the one reconstruction of Fig. 5.1, ``sim.matsuoka.CHAPTER5_STRUCTURE``.
    With either set of constants it keeps two of the three Ch. 4 rules (``check_rules``:
    thumb>ring, index>thumb) and breaks ring>index: the ring touches 0.10 (Fig. 5.2) or 0.11
    (Table 5.1) of the cycle after the index lets go, against a tolerance of 0.05.  Networks on
    the same wiring that keep all three and still rotate the object exist near Table 5.1
    (research/chapter5_rules_search.py); the stages keep the thesis' constants.
    """
    if table not in THESIS_CH5_CONSTANTS:
        raise ValueError(f"table must be '5.1' or '5.2', got {table!r}")
    return matsuoka.thesis_chapter5_network(*THESIS_CH5_CONSTANTS[table])


# --------------------------------------------------------------------------- drivers


def _onset_phases(pattern: ContactPattern | None, fingers) -> np.ndarray:
    """Per finger of FINGERS: phase of its touch onset (the interval not continuing one that ends at 1)."""
    phases = np.full(len(FINGERS), np.nan)
    for finger in fingers:
        spans = pattern.intervals.get(finger, ()) if pattern is not None else ()
        ends = {round(off, 6) for _, off in spans}
        for on, _ in spans:
            if not (on == 0.0 and 1.0 in ends):
                phases[FINGERS.index(finger)] = on
                break
        else:
            if spans:
                phases[FINGERS.index(finger)] = 0.0
    return phases


class CpgDriver:
    """A Matsuoka network started on its steady oscillation; feedback S_i from the fingertip sensors."""

    def __init__(self, network: MatsuokaNetwork, feedback: FeedbackLaw | None = None, dt: float = 0.01,
                 warmup_periods: float = 30.0):
        unknown = [f for f in network.neuron_fingers if f not in FINGERS]
        if unknown or len(set(network.neuron_fingers)) != network.n_neurons:
            raise ValueError(f"neuron_fingers must name distinct fingers among {', '.join(FINGERS)}, "
                             f"got {list(network.neuron_fingers)}")
        self.network, self.feedback = network, feedback
        self.neuron_fingers = network.neuron_fingers
        self.finger_of_neuron = np.array([FINGERS.index(f) for f in network.neuron_fingers])
        # Warm up long enough for the adaptation (τ′) to settle several times over.
        warmup = max(20.0, warmup_periods * network.tau_prime)
        steady = integrate_batch(NetworkBatch.of([network]), warmup, dt)
        period = float(steady.period_s[0])
        if not math.isfinite(period):
            raise ValueError("the network does not oscillate (no steady period)")
        self.period_s = period
        self.contact_durations_s = np.full(len(FINGERS), np.nan)
        self.contact_durations_s[self.finger_of_neuron] = steady.duty[0] * period
        self.onset_phases = _onset_phases(steady.patterns[0], self.neuron_fingers)
        self.stepper = NetworkStepper(network, steady.final_u[0], steady.final_v[0])
        self._advance_to_cycle_start(dt)
        self.s = np.zeros(network.n_neurons)

    def _advance_to_cycle_start(self, dt: float) -> None:
        """Step on to the contact command of the first finger (in FINGERS order, the thumb
        where it has a neuron) whose neuron switches on; ``cycle_start_finger`` names it.

        Ch. 4 cuts cycles at the thumb's touch onset; starting there gives every time of a
        run a place in the pattern (the warm-up alone ends at an arbitrary phase), so the
        disturbance's 25.0 s meets the same grasp whatever the warm-up.  A network none of
        whose neurons switches on keeps the warm-up's state (``cycle_start_finger`` None).
        """
        steps = int(math.ceil(2 * self.period_s / dt))

        def rising(stepper, until=None):
            """Neurons that switch on within two periods (stopping at ``until``'s first rise)."""
            seen, y = set(), output(stepper.u)
            for _ in range(steps):
                new_y = stepper.step(dt)
                seen.update(np.flatnonzero(motion_triggers(y, new_y)[0]).tolist())
                if until in seen:
                    break
                y = new_y
            return seen

        candidates = rising(NetworkStepper(self.network, self.stepper.u, self.stepper.v))
        self.cycle_start_finger = None
        if candidates:
            first = min(candidates, key=lambda k: self.finger_of_neuron[k])
            rising(self.stepper, until=first)
            self.cycle_start_finger = self.neuron_fingers[first]

    @property
    def output(self) -> np.ndarray:
        """The outputs y now (per neuron)."""
        return output(self.stepper.u)

    @property
    def u(self) -> np.ndarray:
        return self.stepper.u

    @property
    def v(self) -> np.ndarray:
        return self.stepper.v

    def step(self, dt: float, s_z: np.ndarray) -> np.ndarray:
        """Advance by dt with the fingertips' vertical sensor values; return the outputs y (per neuron)."""
        if self.feedback is None:
            return self.stepper.step(dt)
        self.s = self.feedback(s_z[self.finger_of_neuron])
        return self.stepper.step(dt, self.s)


class PatternDriver:
    """A fixed contact pattern replayed by rule: output 1 while the finger's phase is a touch phase."""

    def __init__(self, pattern: ContactPattern, period_s: float, resolution: int = 1000):
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s must be positive, got {period_s!r}")
        self.neuron_fingers = tuple(f for f in pattern.fingers if f in FINGERS)
        self.finger_of_neuron = np.array([FINGERS.index(f) for f in self.neuron_fingers])
        self.masks = np.array([pattern.mask(f, resolution) for f in self.neuron_fingers], dtype=float)
        self.period_s, self.resolution, self.t = float(period_s), resolution, 0.0
        self.contact_durations_s = np.full(len(FINGERS), np.nan)
        self.contact_durations_s[self.finger_of_neuron] = [pattern.duty_factor(f) * period_s
                                                           for f in self.neuron_fingers]
        self.onset_phases = _onset_phases(pattern, self.neuron_fingers)
        # Replayed from the pattern's phase 0 (the contact stage's reference finger's touch onset).
        self.cycle_start_finger = None
        self.s = np.zeros(len(self.neuron_fingers))

    @property
    def output(self) -> np.ndarray:
        k = int((self.t / self.period_s % 1.0) * self.resolution) % self.resolution
        return self.masks[:, k]

    def step(self, dt: float, s_z: np.ndarray) -> np.ndarray:
        self.t += dt
        return self.output


# --------------------------------------------------------------------------- closed loop


@dataclass(frozen=True)
class Disturbance:
    """A constant external force on the object (thesis Fig. 5.8: 3.0 N along +z, 25.0–26.5 s)."""

    force_n: tuple[float, float, float] = (0.0, 0.0, 3.0)
    start_s: float = 25.0
    end_s: float = 26.5


@dataclass
class Episode:
    """Everything recorded at the control rate during one closed-loop run."""

    t: np.ndarray
    object_position: np.ndarray  # (T, 3)
    object_quaternion: np.ndarray  # (T, 4) MuJoCo (w, x, y, z)
    yaw: np.ndarray  # unwrapped rotation about the vertical [rad]
    tilt: np.ndarray
    touch: np.ndarray  # (T, 4) normal force on each fingertip [N]
    s_z: np.ndarray  # (T, 4) vertical fingertip sensor value [N]
    y: np.ndarray  # (T, N) neural output
    feedback: np.ndarray  # (T, N) S_i
    mode: np.ndarray  # (T, 4) motion of each finger (fingertip_model.MOTION_NAMES)
    neuron_fingers: tuple[str, ...]
    period_s: float
    settle_s: float
    desired_center: np.ndarray
    wall_s: float
    cpu_s: float = float("nan")  # CPU time of the loop (unaffected by other processes on the machine)
    rotation_direction: int = 1
    disturbance: Disturbance | None = None
    frames: list = field(default_factory=list)  # (t, RGB array) when a renderer was given
    cycle_start_finger: str | None = None  # whose contact command starts the driver's cycles
    # When they start: the step before the hand-over (the driver waited just past that finger's
    # contact command), then every later command of it.  Empty without a cycle_start_finger.
    cycle_starts_s: np.ndarray = field(default_factory=lambda: np.empty(0))

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def displacement(self) -> np.ndarray:
        return np.linalg.norm(self.object_position - self.desired_center, axis=1)


def rotation_direction(contact_durations_s: np.ndarray, onset_phases: np.ndarray) -> int:
    """The sweep direction that keeps the holding fingers apart.

    A touching finger sweeps until it lets go; if the fingers touch in
    counter-clockwise order (thumb 0, index 2π/3, ring 4π/3 rad), sweeping
    clockwise moves each finger away from the next one to land, so the pair
    left holding the object when a finger lets go spreads out instead of
    closing up to less than the 90° a two-finger grasp needs with μ = 1.
    """
    order = [i for i in (0, 1, 3) if np.isfinite(contact_durations_s[i]) and np.isfinite(onset_phases[i])]
    if len(order) < 3:
        return 1
    phases = np.asarray([onset_phases[i] for i in order]) - onset_phases[order[0]]
    phases %= 1.0
    return -1 if phases[1] < phases[2] else 1


def simulate_rotation(driver, duration_s: float, spec: ModelSpec = ModelSpec(), gains: ControlGains = ControlGains(),
                      control_dt: float = 0.01, settle_s: float = 0.5, disturbance: Disturbance | None = None,
                      renderer=None, frame_times_s=(), physics=None, task_type=FingertipTask) -> Episode:
    """Run the fingertip simulator closed-loop for ``duration_s`` simulated seconds.

    The fingertips first grasp the object together (all four approach and
    hold for ``settle_s``); from then on the driver's motion triggers alone
    move them.  The driver waits at the start of its cycle (``CpgDriver``: the first
    finger's contact command) until that hand-over, and is stepped from the control step
    that ends at ``settle_s``; ``Episode.cycle_start_finger`` names the finger.  A driver
    has ``neuron_fingers``, ``finger_of_neuron``, ``period_s``, ``contact_durations_s``,
    ``onset_phases``, ``s`` (the feedback last applied), ``cycle_start_finger``, ``output`` (the outputs now) and
    ``step(dt, s_z) -> y``; drivers carry state (the CPG's u and v): use a fresh one per run.
    ``FingertipTask.control_step`` (sensors, driver, force laws) runs every ``control_dt``;
    between its calls MuJoCo advances the whole control period in one ``mj_step(..., nstep)``
    (physics every ``spec.timestep_s``, the motor forces held), as ``sim.hand_model.simulate_hand``.
    ``physics`` and ``task_type``: another plant for the same controller (default the rig of
    ``spec``; ``sim.hands.rotation.HandRotationTask`` on a ``sim.hands.scene.HandScenePhysics``).
    A ``ClosedLoop`` run to the end: runs that differ only in their push share their start
    through ``simulate_branches``.
    """
    loop = ClosedLoop(driver, spec, gains, control_dt, settle_s, disturbance, renderer, frame_times_s, physics,
                      task_type)
    loop.advance(int(round(duration_s / control_dt)))
    episode = loop.episode()
    loop.close()
    return episode


_KEEP = object()  # ClosedLoop.copy: keep the run's push


class ClosedLoop:
    """One closed-loop run of ``simulate_rotation`` that stops where asked, can be copied, and gives its
    ``Episode`` so far: the physics, the controller (``task``, the driver in it) and the record.

    ``advance(steps)`` runs the control loop on to ``steps`` control steps from the start;
    ``episode()`` is what ``simulate_rotation`` returns for a run of that many steps (the same
    numbers to the bit: ``simulate_rotation`` is this run advanced once).  ``copy(push)`` is the run
    as it stands, to go on on its own, with another push that has not started yet: a push acts from
    the first control step at or after its ``start_s`` (``steps_before``), so until then a pushed run
    is the unpushed run step for step, and the runs of one driver and model that differ only in their
    push can share everything before it (``simulate_branches``).

    The copy is a physics of the same model (shared) whose MjData is the original's (``mj_copyData``:
    positions, velocities, contacts, warm start, sensors), and a deep copy of the rest (the task's
    modes and targets, the driver's CPG state, the record) with every reference to the original's
    physics or MjData (the task's ``_data``, a hand task's ``_physics``) moved to the copy's.  Its
    ``wall_s`` and ``cpu_s`` go on from the original's: an episode's times count the stretch it
    shares.  A run that draws frames (``renderer``) is not copied (the renderer holds a GL context).
    """

    def __init__(self, driver, spec: ModelSpec = ModelSpec(), gains: ControlGains = ControlGains(),
                 control_dt: float = 0.01, settle_s: float = 0.5, disturbance: Disturbance | None = None,
                 renderer=None, frame_times_s=(), physics=None, task_type=FingertipTask):
        self.physics = FingertipPhysics.of(spec) if physics is None else physics
        self.driver, self.control_dt, self.settle_s = driver, control_dt, settle_s
        self.direction = rotation_direction(driver.contact_durations_s, driver.onset_phases)
        self.task = task_type(driver, gains, control_dt, settle_s, self.direction, disturbance)
        self._substeps = self.task.substeps(self.physics.spec.timestep_s)
        self.task.initialize_episode(self.physics)
        self.renderer, self._frame_times, self.frames = renderer, sorted(frame_times_s), []
        self.steps = 0  # control steps done; the physics is at time steps · control_dt
        self.wall_s = self.cpu_s = 0.0  # spent advancing (a copy's include the original's)
        # The record, one row per control step (the state before it), grown as the run goes on.
        n_neurons = len(driver.neuron_fingers)
        self._pose = np.zeros((0, 7))  # object position and quaternion, as MuJoCo's free joint stores them
        self._touch, self._s_z = np.zeros((0, 4)), np.zeros((0, 4))
        self._y, self._s = np.zeros((0, n_neurons)), np.zeros((0, n_neurons))
        self._mode = np.zeros((0, 4), dtype=np.int8)

    def _reserve(self, rows: int) -> None:
        """Room in the record for ``rows`` rows (doubling, so a long run grows it a few times)."""
        if rows <= len(self._pose):
            return
        rows = max(rows, 2 * len(self._pose))
        for name in ("_pose", "_touch", "_s_z", "_y", "_s", "_mode"):
            old = getattr(self, name)
            new = np.zeros((rows, old.shape[1]), dtype=old.dtype)
            new[:len(old)] = old
            setattr(self, name, new)

    def _record(self, k: int) -> None:
        """Row ``k`` of the record: the state before control step ``k`` (and its frame, if one is due)."""
        task = self.task
        # s_z: the vertical force on each fingertip, +z up (as FingertipPhysics.tip_sensor_forces).
        adr = task._object_qpos
        self._pose[k], self._touch[k], self._s_z[k], self._mode[k] = (
            task._data.qpos[adr:adr + 7], task.tip_touch(), task.vertical_tip_forces(), task.mode)
        if self._frame_times and k * self.control_dt >= self._frame_times[0] - 1e-9 and self.renderer is not None:
            self.frames.append((float(k * self.control_dt), self.renderer(self.physics)))
            self._frame_times.pop(0)

    def steps_before(self, time_s: float) -> int:
        """How many control steps start before ``time_s`` (k · control_dt < time_s, as the task
        compares times): a push from ``time_s`` on acts from this step on."""
        dt = self.task.control_dt
        k = max(0, math.ceil(time_s / dt))
        while k > 0 and (k - 1) * dt >= time_s:
            k -= 1
        while k * dt < time_s:
            k += 1
        return k

    def advance(self, steps: int) -> None:
        """Run the closed loop on until ``steps`` control steps are done (no fewer than now)."""
        if steps < self.steps:
            raise ValueError(f"the run is at step {self.steps}, past {steps}")
        self._reserve(steps + 1)
        task, substeps = self.task, self._substeps
        raw_model, data = self.physics.model.ptr, self.physics.data.ptr
        y_log, s_log = self._y, self._s
        wall, cpu = time.perf_counter(), time.process_time()
        for k in range(self.steps, steps):
            self._record(k)
            task.control_step()
            y_log[k], s_log[k] = task.y, task.s
            physics_clock.step(raw_model, data, substeps)
        self.wall_s += time.perf_counter() - wall
        self.cpu_s += time.process_time() - cpu
        self.steps = steps

    def episode(self) -> Episode:
        """The run from its start to now (the state now its last row), as ``simulate_rotation``
        returns it; the run can go on after it."""
        n, driver, dt = self.steps, self.driver, self.control_dt
        self._reserve(n + 1)
        self._record(n)
        # The last row has no control step of its own: it repeats the outputs and feedback before it.
        self._y[n], self._s[n] = (self._y[n - 1], self._s[n - 1]) if n else (0.0, 0.0)
        t = np.arange(n + 1) * dt
        y_log, s_log = self._y[:n + 1].copy(), self._s[:n + 1].copy()
        handover = self.task.handover_step
        cycle_starts = np.empty(0)  # also before the hand-over (a run read that early)
        if driver.cycle_start_finger is not None and handover <= n:
            y = y_log[handover:, list(driver.neuron_fingers).index(driver.cycle_start_finger)]
            rises = handover + 1 + np.flatnonzero(motion_triggers(y[:-1], y[1:])[0])  # its contact commands
            cycle_starts = np.concatenate([[max(0.0, t[handover] - dt)], t[rises]])
        pose = self._pose[:n + 1]
        position, quaternion = pose[:, :3].copy(), pose[:, 3:].copy()
        yaw, tilt = physics_util.yaw_and_tilt(quaternion)
        return Episode(t, position, quaternion, yaw, tilt, self._touch[:n + 1].copy(), self._s_z[:n + 1].copy(),
                       y_log, s_log, self._mode[:n + 1].copy(), tuple(driver.neuron_fingers), driver.period_s,
                       self.settle_s, self.task.o_d.copy(), self.wall_s, self.cpu_s, self.direction,
                       self.task.disturbance, list(self.frames), driver.cycle_start_finger, cycle_starts)

    def close(self) -> None:
        """Close the renderer, if any."""
        if self.renderer is not None and hasattr(self.renderer, "close"):
            self.renderer.close()

    def copy(self, disturbance=_KEEP) -> "ClosedLoop":
        """This run as it stands, to be advanced on its own; with ``disturbance`` (a ``Disturbance``
        or None), the copy's push is that one.  A push is replaced only while neither has acted:
        no control step done at or after its start."""
        if self.renderer is not None:
            raise ValueError("a run that draws frames is not copied (its renderer holds a GL context)")
        if disturbance is not _KEEP:
            for push in (self.task.disturbance, disturbance):
                if push is not None and self.steps > self.steps_before(push.start_s):
                    raise ValueError(f"the run is at {self.steps * self.control_dt:g} s, past the push at "
                                     f"{push.start_s:g} s: the pushes differ in what is done")
        physics = self.physics
        twin = _copy_physics(physics)
        memo = {id(physics): twin, id(physics.data): twin.data, id(physics.data.ptr): twin.data.ptr,
                id(physics.model): twin.model, id(physics.model.ptr): twin.model.ptr}
        for name, value in vars(physics).items():  # the model side (spec, mjcf_model, ...) shared, not copied
            if name in vars(twin) and vars(twin)[name] is value:
                memo[id(value)] = value
        copied = copy.deepcopy(self, memo)
        if disturbance is not _KEEP:
            copied.task.disturbance = disturbance
        return copied


def _copy_physics(physics):
    """A physics of the same (shared) model in the same state to the bit: dm_control's
    ``copy(share_model=True)``, whose MjData is then overwritten with the original's
    (``mj_copyData``), since dm_control's copy recomputes the forward dynamics at the current
    positions (``after_reset``) where the original holds what its last ``mj_step`` left (the
    sensors and contacts of the step's start).  What a subclass set on the original after it was
    built (``FingertipPhysics``' spec and mjcf_model) is set on the copy too, the same objects."""
    twin = physics.copy(share_model=True)
    mujoco.mj_copyData(twin.data.ptr, physics.model.ptr, physics.data.ptr)
    for name, value in vars(physics).items():
        if name not in vars(twin) and name != "_contexts":  # rendering contexts stay the original's
            setattr(twin, name, value)
    return twin


def simulate_branches(driver, runs, spec: ModelSpec = ModelSpec(), gains: ControlGains = ControlGains(),
                      control_dt: float = 0.01, settle_s: float = 0.5, physics=None,
                      task_type=FingertipTask) -> list[Episode]:
    """``simulate_rotation(driver, duration_s, spec, gains, control_dt, settle_s, push)`` for each
    ``(duration_s, push)`` of ``runs`` (push a ``Disturbance`` or None), each as if from a fresh
    copy of ``driver``: the same episodes to the bit, with what they share simulated once.

    Until its push acts (``ClosedLoop.steps_before``) a pushed run is the run without a push, so
    one run without a push (driven by ``driver``) goes on to the latest branch point, and each run
    is a ``ClosedLoop.copy`` of it taken where its push starts, with its push, advanced to its own
    end (a run without a push, or whose push starts after its end, is that run at its end).
    Each episode's ``wall_s`` and ``cpu_s`` count the stretch it shares with the others.
    """
    base = ClosedLoop(driver, spec, gains, control_dt, settle_s, physics=physics, task_type=task_type)
    ends = [int(round(duration_s / control_dt)) for duration_s, _ in runs]
    forks = [end if push is None else min(end, base.steps_before(push.start_s))
             for end, (_, push) in zip(ends, runs)]
    episodes: list[Episode | None] = [None] * len(runs)
    for i in sorted(range(len(runs)), key=forks.__getitem__):
        base.advance(forks[i])
        push = runs[i][1]
        if push is None:
            episodes[i] = base.episode()
        else:
            branch = base.copy(push)
            branch.advance(ends[i])
            episodes[i] = branch.episode()
    return episodes


def rotation_metrics(episode: Episode, drop_distance_m: float = 0.02) -> dict:
    """The simulation keys of metrics.json except pattern_error_vs_human.

    Every value is a pure function of the simulated episode, so reruns give the same bytes;
    how fast the machine ran it is in ``timing`` (a measurement, not a result).
    """
    rotation = float(episode.yaw[-1] - episode.yaw[0])
    cycles = (episode.duration_s - episode.settle_s) / episode.period_s
    return {
        "sim_duration_s": episode.duration_s,
        "rotation_rad": rotation,
        "rotation_rad_per_cycle": rotation / cycles if cycles > 0 else float("nan"),
        "dropped": bool(episode.displacement.max() > drop_distance_m),
        "max_tilt_rad": float(episode.tilt.max()),
    }


def timing(episode: Episode) -> dict:
    """How long the closed loop took on this machine: wall and CPU seconds, and ``realtime_factor``
    (simulated seconds per wall-clock second).  It changes with the machine and its load, so it
    is kept out of the results (``TIMINGS``), which are the same bytes on every run."""
    return {"sim_duration_s": episode.duration_s, "wall_s": round(episode.wall_s, 3), "cpu_s": round(episode.cpu_s, 3),
            "realtime_factor": round(episode.duration_s / episode.wall_s, 2) if episode.wall_s > 0 else None}
