"""Stage ``fingertip``: each subject's fitted CPG drives the Ch. 5.3 fingertip simulator.

Library API:

- ``CpgDriver`` (a Matsuoka network, optionally with the force feedback of
  Eq. 5.4) and ``PatternDriver`` (a fixed phase pattern, e.g. a demo subject's
  typical pattern replayed by rule) produce each finger's neural output; the
  rises and falls of that output are the motion triggers.
- ``simulate_rotation(driver, duration_s, …) -> Episode`` runs the closed loop
  in dm_control: sensors → feedback → CPG → triggers → motions → forces → physics.
- ``rotation_metrics(episode)`` gives the metrics.json keys of results.md but ``realtime_factor``,
  a wall-clock measurement written apart (``timing``, ``TIMINGS``).

The stage, per ``derived/cpg/<subject>_<condition>.json``: simulate, write the
fingertip contacts as a ``/fsr`` run in the raw data contract
(``derived/sim/<s>_<c>/fsr.mcap``), analyse it with the contact stage's library
against the human typical pattern, and write metrics.json, figures and a filmstrip.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.errors import Defect, InputError
from pipeline.rawio import ENCODINGS
from pipeline.pattern import ContactPattern
from pipeline.settings import NON_NEGATIVE, POSITIVE, Interval, Options, Pair, Relation, Settings, optional

from . import physics_util
from .fingertip_model import (FINGERS, ControlGains, FeedbackLaw, FingertipPhysics, FingertipTask, ModelSpec)
from . import matsuoka
from .matsuoka import MatsuokaNetwork, NetworkBatch, NetworkStepper, integrate_batch, motion_triggers, output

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
                      renderer=None, frame_times_s=()) -> Episode:
    """Run the fingertip simulator closed-loop for ``duration_s`` simulated seconds.

    The fingertips first grasp the object together (all four approach and
    hold for ``settle_s``); from then on the driver's motion triggers alone
    move them.  The driver waits at the start of its cycle (``CpgDriver``: the first
    finger's contact command) until that hand-over, and is stepped from the control step
    that ends at ``settle_s``; ``Episode.cycle_start_finger`` names the finger.  A driver
    has ``neuron_fingers``, ``finger_of_neuron``, ``period_s``, ``contact_durations_s``,
    ``onset_phases``, ``s`` (the feedback last applied), ``cycle_start_finger``, ``output`` (the outputs now) and
    ``step(dt, s_z) -> y``; drivers carry state (the CPG's u and v): use a fresh one per run.
    Control (sensors, CPG, force laws) runs every ``control_dt``; the physics every
    ``spec.timestep_s`` with the forces held in between.
    """
    substeps = int(round(control_dt / spec.timestep_s))
    if substeps < 1 or abs(substeps * spec.timestep_s - control_dt) > 1e-9:
        raise ValueError(f"control_dt={control_dt} must be a whole multiple of the physics timestep {spec.timestep_s}")
    sim = FingertipPhysics(spec)
    direction = rotation_direction(driver.contact_durations_s, driver.onset_phases)
    task = FingertipTask(sim, gains, driver.period_s, driver.contact_durations_s, direction)
    task.hold_until_s = settle_s
    n = int(round(duration_s / control_dt))
    # The control step that ends at settle_s (an index, not a float comparison of times).
    handover = max(0, int(round(settle_s / control_dt)) - 1)
    n_neurons = len(driver.neuron_fingers)
    t = np.arange(n + 1) * control_dt
    pose = np.zeros((n + 1, 7))  # object position and quaternion, as MuJoCo's free joint stores them
    sensors = np.zeros((n + 1, sim.physics.model.nsensordata))  # all sensor values, split after the loop
    y_log, s_log = np.zeros((n + 1, n_neurons)), np.zeros((n + 1, n_neurons))
    mode = np.zeros((n + 1, 4), dtype=np.int8)
    driven = np.zeros(4, dtype=bool)
    driven[driver.finger_of_neuron] = True
    finger_of_neuron = driver.finger_of_neuron
    all_fingers_in_order = np.array_equal(finger_of_neuron, np.arange(4))
    finger_y = np.zeros(4)
    was_active = b""  # which outputs were > 0 at the last step, as bytes (cheap to compare)
    # Addresses into MuJoCo's flat arrays, read every control step.
    data, pose_adr = sim.physics.data.ptr, slice(sim.object_qpos, sim.object_qpos + 7)
    touch_adr, force_z_adr = sim.touch_adr, sim.force_adr[:, 2]
    task.command(0.0, driven, np.zeros(4, dtype=bool))
    frame_times = sorted(frame_times_s)
    frames = []
    started = False
    push = np.asarray(disturbance.force_n, dtype=float) if disturbance is not None else None
    push_on = False
    wall, cpu = time.perf_counter(), time.process_time()
    times = t.tolist()  # Python floats: numpy scalars would slow every comparison in the loop and controller
    for k in range(n + 1):
        now = times[k]
        sensordata = data.sensordata
        pose[k], sensors[k], mode[k] = data.qpos[pose_adr], sensordata, task.mode
        if frame_times and now >= frame_times[0] - 1e-9 and renderer is not None:
            frames.append((float(now), renderer(sim.physics)))
            frame_times.pop(0)
        if k == n:
            y_log[k], s_log[k] = y_log[k - 1], s_log[k - 1]
            break
        if k >= handover:
            y = driver.step(control_dt, -sensordata[force_z_adr])  # as tip_sensor_forces: force on the tip, +z up
        else:
            y = driver.output
        y_log[k], s_log[k] = y, driver.s
        if all_fingers_in_order:
            new_finger_y = y
        else:
            new_finger_y = finger_y.copy()
            new_finger_y[finger_of_neuron] = y
        if k >= handover:
            if not started:
                # Hand over to the CPG: fingers whose neuron is silent let go.
                task.command(now, np.zeros(4, dtype=bool), driven & (new_finger_y <= 0))
                started, was_active = True, (new_finger_y > 0).tobytes()
            else:
                active = (new_finger_y > 0).tobytes()
                if active != was_active:  # some output crossed 0: a motion trigger
                    contact, release = motion_triggers(finger_y, new_finger_y)
                    task.command(now, contact & driven, release & driven)
                was_active = active
        finger_y = new_finger_y
        sim.set_tip_forces(task.control(now))
        if push is not None:
            pushing = disturbance.start_s <= now < disturbance.end_s
            if pushing != push_on:
                sim.set_object_force(push if pushing else np.zeros(3))
                push_on = pushing
        sim.step(substeps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    cycle_starts = np.empty(0)
    if driver.cycle_start_finger is not None:
        y = y_log[handover:, list(driver.neuron_fingers).index(driver.cycle_start_finger)]
        rises = handover + 1 + np.flatnonzero(motion_triggers(y[:-1], y[1:])[0])  # its contact commands
        cycle_starts = np.concatenate([[max(0.0, t[handover] - control_dt)], t[rises]])
    position, quaternion = pose[:, :3].copy(), pose[:, 3:].copy()
    touch, s_z = sensors[:, touch_adr], -sensors[:, force_z_adr]
    yaw, tilt = physics_util.yaw_and_tilt(quaternion)
    if renderer is not None and hasattr(renderer, "close"):
        renderer.close()
    return Episode(t, position, quaternion, yaw - yaw[0], tilt, touch, s_z, y_log, s_log, mode, tuple(driver.neuron_fingers),
                   driver.period_s, settle_s, task.o_d.copy(), wall, cpu, direction, disturbance,
                   frames, driver.cycle_start_finger, cycle_starts)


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


# Where the stage writes each simulation's ``timing``: beside derived/ (DIR/timings/fingertip/<key>.json),
# never under it, so no DVC output and no result holds a wall-clock number (git ignores the folder).
TIMINGS = Path("timings") / "fingertip"


# --------------------------------------------------------------------------- stage


MODEL_KNOBS = ("object_diameter_mm", "object_mass_kg", "gravity_m_s2", "friction", "torsional_friction_m")
GAIN_KNOBS = ("finger_sweep_rad", "sweep_fraction")


@dataclass(frozen=True)
class Params(Settings):
    # Simulated seconds per subject (the thesis shows 40 s; Fig. 5.7 the window 20–40 s).
    duration_s: float = 60.0
    # Sensors, CPG and force laws run at this step (100 Hz); the physics at 1 ms.
    control_dt_s: float = 0.01
    # The four fingertips first grasp the object together for this long.
    settle_s: float = 0.5
    # The physical constants and controller knobs this stage exposes (MODEL_KNOBS, GAIN_KNOBS):
    # their defaults and constraints are fingertip_model's ModelSpec and ControlGains.
    object_diameter_mm: float = ModelSpec.object_diameter_mm
    object_mass_kg: float = ModelSpec.object_mass_kg
    gravity_m_s2: float = ModelSpec.gravity_m_s2
    friction: float = ModelSpec.friction
    torsional_friction_m: float = ModelSpec.torsional_friction_m
    # The finger that touches longest sweeps this far per contact (rad); a touching finger's
    # target reaches the end of its sweep after sweep_fraction of its planned contact time.
    finger_sweep_rad: float = ControlGains.finger_sweep_rad
    sweep_fraction: float = ControlGains.sweep_fraction
    # The object counts as dropped once its centre strays this far from o_d.
    drop_distance_m: float = 0.02
    # Touch threshold written into the simulated log as its fsr_threshold [N] (None: the
    # contact stage's data-driven two-level rule, which assumes one touch level; simulated
    # contact forces have several, as the grip changes with the number of holding fingers).
    # It must clear the contact stage's hysteresis band (± hysteresis × span) above 0 N.
    fsr_threshold_n: float | None = 0.1
    # The contact analysis keeps simulated cycles within this fraction of the CPG's period
    # (the human range, 0.7–0.8 s, fits the human rhythm, not every fitted network's).
    cycle_tolerance: float = 0.15
    figure_window_s: tuple[float, float] = (20.0, 40.0)
    filmstrip_frames: int = 6
    figures: bool = True
    # The force feedback of Eq. 5.4 on the fitted networks, as the thesis runs its Ch. 5
    # simulation (k_s, s_min: the disturbance stage's defaults).  Without a push the fingertips
    # read about −0.03 N, below the −s_min threshold, so S_i stays 0 save at impacts.
    feedback: bool = True
    feedback_gain: float = 2.0
    s_min_n: float = -0.3
    # Sample block encoding of the simulated fsr.mcap (raw data contract: json or protobuf).
    log_encoding: str = "json"

    CONSTRAINTS = {**{name: ModelSpec.CONSTRAINTS[name] for name in MODEL_KNOBS},
                   **{name: ControlGains.CONSTRAINTS[name] for name in GAIN_KNOBS},
                   "duration_s": POSITIVE, "control_dt_s": POSITIVE, "drop_distance_m": POSITIVE,
                   "settle_s": NON_NEGATIVE, "fsr_threshold_n": optional(POSITIVE),
                   "cycle_tolerance": Interval(0, 1, "neither"), "figure_window_s": Pair(NON_NEGATIVE),
                   "filmstrip_frames": NON_NEGATIVE, "log_encoding": Options(ENCODINGS),
                   "feedback_gain": FeedbackLaw.CONSTRAINTS["gain"], "s_min_n": FeedbackLaw.CONSTRAINTS["s_min_n"]}
    RELATIONS = (Relation(("settle_s", "duration_s"), "settle_s < duration_s", lambda settle, duration: settle < duration),)

    def feedback_law(self) -> FeedbackLaw | None:
        law = FeedbackLaw(self.feedback_gain, self.s_min_n)
        return law if self.feedback else None

    def model_spec(self) -> ModelSpec:
        return ModelSpec(**{name: getattr(self, name) for name in MODEL_KNOBS})

    def gains(self) -> ControlGains:
        return ControlGains(**{name: getattr(self, name) for name in GAIN_KNOBS})


def read_network(path: Path) -> MatsuokaNetwork:
    """The network of a ``cpg/<subject>_<condition>.json`` file; InputError naming the file otherwise."""
    from pipeline.contract import read_json

    data = read_json(path, "run the cpg stage first")
    try:
        if not isinstance(data, dict):
            raise ValueError("expected a JSON object")
        return MatsuokaNetwork.from_json(data)
    except (ValueError, TypeError, KeyError) as exc:
        raise InputError(Defect(str(path), "network", f"{exc}; expected the keys of results.md "
                                                      "(tau, tau_prime, beta, u0, weights, neuron_fingers)")) from None


def analyse_simulated_log(run_file, period_s: float, contact_params, tolerance: float):
    """The simulated log's typical pattern by the contact stage's own analysis, or (None, reason)."""
    import dataclasses

    from pipeline.contact_analysis import typical_pattern_of
    from pipeline.rawio import read_run

    recording = read_run(run_file.path, run_file)
    if recording.errors:
        return None, "; ".join(str(d) for d in recording.errors)
    params = dataclasses.replace(contact_params, min_cycle_s=period_s * (1 - tolerance),
                                 max_cycle_s=period_s * (1 + tolerance), target_period_s=period_s, figures=False)
    try:
        return typical_pattern_of([recording], params), ""
    except InputError as exc:
        return None, "; ".join(d.problem for d in exc.defects)


def _filmstrip_times(params: Params, period_s: float) -> list[float]:
    """Frames over one cycle in the middle of the run: the finger gait, not arbitrary headings."""
    if params.filmstrip_frames == 0:
        return []
    start = max(params.settle_s, 0.5 * params.duration_s - 0.5 * period_s)
    span = min(period_s, params.duration_s - start)
    return [start + span * k / params.filmstrip_frames for k in range(params.filmstrip_frames)]


def validate_subject(key: str, network_path: Path, human: ContactPattern | None, params: Params,
                     contact_params, files, timing_path: Path) -> dict:
    """Simulate one fitted network and write its simulation folder (``files``: the run's
    contract.Files; its ``timing`` to ``timing_path``); return metrics.json's content."""
    from pipeline.atomic import write_bytes, write_json
    from pipeline.pattern import pattern_error

    from .render import FrameGrabber, filmstrip_png

    subject, condition = key.split("_", 1)
    network = read_network(network_path)
    try:
        driver = CpgDriver(network, params.feedback_law(), params.control_dt_s)
    except ValueError as exc:
        raise InputError(Defect(str(network_path), "network", str(exc))) from None
    grabber = FrameGrabber() if params.filmstrip_frames else None
    episode = simulate_rotation(driver, params.duration_s, params.model_spec(), params.gains(), params.control_dt_s,
                                params.settle_s, renderer=grabber,
                                frame_times_s=_filmstrip_times(params, driver.period_s))
    metrics = rotation_metrics(episode, params.drop_distance_m)
    figures = files.simulation_figures(key)
    run_file = physics_util.write_contact_log(files.contact_log(key), subject, condition, episode.touch,
                                              1.0 / params.control_dt_s, FINGERS, params.object_diameter_mm,
                                              params.fsr_threshold_n, {"source": "fingergait fingertip simulation"},
                                              encoding=params.log_encoding)
    simulated, reason = analyse_simulated_log(run_file, driver.period_s, contact_params, params.cycle_tolerance)
    error = pattern_error(simulated, human) if simulated is not None and human is not None else None
    if human is None:
        reason = reason or "no human typical pattern for this subject and condition"
    metrics = {**metrics, "pattern_error_vs_human": error, "force_feedback": params.feedback}
    metrics = {k: (round(v, 9) if isinstance(v, float) else v) for k, v in metrics.items()}
    write_json(timing_path, timing(episode))
    frames = [(t, f) for t, f in episode.frames if f is not None]
    if frames:
        write_bytes(figures / "filmstrip.png", filmstrip_png(frames, f"{key}: one CPG cycle"))
        filmstrip = (figures / "filmstrip.png").relative_to(files.simulation(key)).as_posix()
    elif grabber is None:
        filmstrip = "not rendered: filmstrip_frames is 0"
    else:
        filmstrip = "not rendered: no frame was grabbed"
    write_json(files.metrics(key), metrics)
    write_json(files.details(key), {
        "period_s": round(driver.period_s, 9),
        "rotation_direction": "counter-clockwise" if episode.rotation_direction > 0 else "clockwise",
        "max_displacement_m": round(float(episode.displacement.max()), 9),
        "simulated_pattern": simulated.to_json() if simulated is not None else None,
        "simulated_pattern_n_cycles": simulated.n_cycles if simulated is not None else 0,
        "human_pattern": human.to_json() if human is not None else None,
        "pattern_error_note": reason,
        "contact_log": files.contact_log(key).name,
        "filmstrip": filmstrip,
        "filmstrip_renderer": grabber.renderer if frames else None,
    })
    if params.figures:
        from .fingertip_figures import neural_sensor_figure, rotation_figure

        write_bytes(figures / "rotation.png", rotation_figure({key: episode}, f"{key}, fitted CPG"))
        write_bytes(figures / "neural_sensor.png",
                    neural_sensor_figure(episode, params.figure_window_s, f"{key}: neural output and fingertip sensor (z)"))
    print(f"fingertip {key}: rotation {metrics['rotation_rad']:.2f} rad, dropped {metrics['dropped']}, "
          f"pattern error vs human {error if error is None else round(error, 3)}; filmstrip: {filmstrip}"
          + (f" ({grabber.renderer})" if frames else ""))
    return metrics


def _validate_job(args):
    return validate_subject(*args)


def run(context, only=None) -> None:
    from pipeline.contract import read_pattern_rows
    from pipeline.pattern import pattern_from_rows
    from pipeline.settings import ContactParams

    params = context.stage_params("fingertip", Params)
    contact_params = context.stage_params("contact", ContactParams)
    files = context.files
    networks = files.networks()
    if only:
        unknown = sorted(set(only) - set(networks))
        if unknown:
            raise InputError([Defect(str(files.stage_folder("cpg")), key, f"no fitted network {key}.json (have: "
                                                       f"{', '.join(networks) or 'none'})") for key in unknown])
        networks = {k: v for k, v in networks.items() if k in set(only)}
    if not networks:
        # A study without rotate runs, or whose every subject the cpg stage skipped (its QC says
        # why): nothing to validate, and the rest of the study's results still stand.
        print(f"fingertip: no fitted networks in {files.stage_folder('cpg')}: nothing to simulate", file=sys.stderr)
        return
    fitted = {}
    for key, path in networks.items():
        files.simulation_figures(key).mkdir(parents=True, exist_ok=True)  # a declared DVC output, even empty
        reason = _placeholder_reason(path)
        if reason is None:
            fitted[key] = path
        else:
            _no_network(files, key, reason)
    jobs = [(key, path, pattern_from_rows(read_pattern_rows(files.pattern(key)).to_dict("records")), params,
             contact_params, files, context.out / TIMINGS / f"{key}.json") for key, path in fitted.items()]
    context.map(_validate_job, jobs, desc="fingertip")


def _placeholder_reason(path: Path) -> str | None:
    """Why the cpg stage left ``path`` without a network, None for a fitted network (or an
    unreadable file: read_network names the problem when the job reads it)."""
    from pipeline.contract import no_network_reason, read_json

    try:
        return no_network_reason(read_json(path))
    except InputError:
        return None


def _no_network(files, key: str, reason: str) -> None:
    """A subject the cpg stage left without a network: its two declared files repeat the cpg
    placeholder (DVC needs them), and the outputs of an earlier simulation of it go, since they
    no longer hold."""
    from pipeline.contract import write_no_network

    files.contact_log(key).unlink(missing_ok=True)
    figures = files.simulation_figures(key)
    for figure in figures.glob("*.png") if figures.is_dir() else ():
        figure.unlink()
    write_no_network(files.metrics(key), key, reason)
    write_no_network(files.details(key), key, reason)
    print(f"fingertip {key}: not simulated: {reason}", file=sys.stderr)
