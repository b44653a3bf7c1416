"""Stage ``fingertip``: each subject's fitted CPG drives the Ch. 5.3 fingertip rig (``sim.fingertip_rotation``).

Per ``derived/cpg/<subject>_<condition>.json`` (``run_subject``): simulate the network
(``simulate_subject``), write the fingertip contacts as a ``/fsr`` run in the raw data contract
(``derived/sim/<s>_<c>/fsr.mcap``), analyse that log with the contact stage's library against
the human typical pattern (``compare_with_human``), and write metrics.json, details.json,
figures and a filmstrip.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import Defect, InputError
from pipeline.rawio import ENCODINGS
from pipeline.pattern import ContactPattern
from pipeline.settings import NON_NEGATIVE, POSITIVE, Interval, Options, Pair, Relation, Settings, optional

from . import physics_util
from .fingertip_model import FINGERS, ControlGains, FeedbackLaw, ModelSpec
from .fingertip_rotation import CpgDriver, Episode, rotation_metrics, simulate_rotation, timing
from .matsuoka import MatsuokaNetwork

# Where the stage writes each simulation's ``timing``: beside derived/ (DIR/timings/fingertip/<key>.json),
# never under it, so no DVC output and no result holds a wall-clock number (git ignores the folder).
TIMINGS = Path("timings") / "fingertip"


# --------------------------------------------------------------------------- stage


MODEL_KNOBS = ("object_diameter_mm", "object_mass_kg", "gravity_m_s2", "friction", "torsional_friction_m")
GAIN_KNOBS = ("finger_sweep_rad", "sweep_fraction", "grip_law")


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
    # How the rotating fingers hold the object: "eq_5_7" (the thesis' Ch. 5 grip) or
    # "eqs_6_5_to_6_7" (the Ch. 6 distribution at contacts sensed by Appendix B; ControlGains).
    grip_law: str = ControlGains.grip_law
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


def simulate_subject(network_path: Path, params: Params) -> tuple[CpgDriver, Episode, "FrameGrabber | None"]:
    """Run the network of ``network_path`` on the rig (with a frame grabber when filmstrip frames
    are asked for); InputError naming the file for a network that does not oscillate."""
    from .render import FrameGrabber

    network = read_network(network_path)
    try:
        driver = CpgDriver(network, params.feedback_law(), params.control_dt_s)
    except ValueError as exc:
        raise InputError(Defect(str(network_path), "network", str(exc))) from None
    grabber = FrameGrabber() if params.filmstrip_frames else None
    episode = simulate_rotation(driver, params.duration_s, params.model_spec(), params.gains(), params.control_dt_s,
                                params.settle_s, renderer=grabber,
                                frame_times_s=_filmstrip_times(params, driver.period_s))
    return driver, episode, grabber


def write_simulated_log(key: str, episode: Episode, params: Params, files):
    """The fingertip touch forces as the subject's simulated ``/fsr`` run; its ``RunFile``."""
    subject, condition = key.split("_", 1)
    return physics_util.write_contact_log(files.contact_log(key), subject, condition, episode.touch,
                                          1.0 / params.control_dt_s, FINGERS, params.object_diameter_mm,
                                          params.fsr_threshold_n, {"source": "fingergait fingertip simulation"},
                                          encoding=params.log_encoding)


def compare_with_human(run_file, period_s: float, human: ContactPattern | None, params: Params, contact_params):
    """(simulated typical pattern or None, its error against ``human`` or None, why either is missing)."""
    from pipeline.pattern import pattern_error

    simulated, reason = analyse_simulated_log(run_file, period_s, contact_params, params.cycle_tolerance)
    error = pattern_error(simulated, human) if simulated is not None and human is not None else None
    if human is None:
        reason = reason or "no human typical pattern for this subject and condition"
    return simulated, error, reason


def subject_metrics(episode: Episode, params: Params, pattern_error: float | None) -> dict:
    """metrics.json's content (results.md), floats rounded to 9 decimals."""
    metrics = {**rotation_metrics(episode, params.drop_distance_m), "pattern_error_vs_human": pattern_error,
               "force_feedback": params.feedback}
    return {k: (round(v, 9) if isinstance(v, float) else v) for k, v in metrics.items()}


def write_filmstrip(key: str, episode: Episode, grabber, files) -> str:
    """figures/filmstrip.png from the grabbed frames (``grabber``: the FrameGrabber or None); the path
    details.json names, or why there is none."""
    from pipeline.atomic import write_bytes

    from .render import filmstrip_png

    frames = [(t, f) for t, f in episode.frames if f is not None]
    if frames:
        write_bytes(files.simulation_figures(key) / "filmstrip.png", filmstrip_png(frames, f"{key}: one CPG cycle"))
        return (files.simulation_figures(key) / "filmstrip.png").relative_to(files.simulation(key)).as_posix()
    return "not rendered: filmstrip_frames is 0" if grabber is None else "not rendered: no frame was grabbed"


def subject_details(key: str, driver: CpgDriver, episode: Episode, simulated, human, reason: str, filmstrip: str,
                    renderer: str | None, files) -> dict:
    """details.json's content: what metrics.json rests on."""
    return {
        "period_s": round(driver.period_s, 9),
        "rotation_direction": "counter-clockwise" if episode.rotation_direction > 0 else "clockwise",
        "max_displacement_m": round(float(episode.displacement.max()), 9),
        "simulated_pattern": simulated.to_json() if simulated is not None else None,
        "simulated_pattern_n_cycles": simulated.n_cycles if simulated is not None else 0,
        "human_pattern": human.to_json() if human is not None else None,
        "pattern_error_note": reason,
        "contact_log": files.contact_log(key).name,
        "filmstrip": filmstrip,
        "filmstrip_renderer": renderer,
    }


def write_subject_figures(key: str, episode: Episode, params: Params, files) -> None:
    """rotation.png and neural_sensor.png (thesis Figs. 5.6, 5.7) of one subject's run."""
    from pipeline.atomic import write_bytes

    from .fingertip_figures import neural_sensor_figure, rotation_figure

    figures = files.simulation_figures(key)
    write_bytes(figures / "rotation.png", rotation_figure({key: episode}, f"{key}, fitted CPG"))
    write_bytes(figures / "neural_sensor.png",
                neural_sensor_figure(episode, params.figure_window_s, f"{key}: neural output and fingertip sensor (z)"))


def run_subject(key: str, network_path: Path, human: ContactPattern | None, params: Params,
                contact_params, files, timing_path: Path) -> dict:
    """One subject's simulation folder (``files``: the run's contract.Files; the ``timing`` to
    ``timing_path``); returns metrics.json's content."""
    from pipeline.atomic import write_json

    driver, episode, grabber = simulate_subject(network_path, params)
    run_file = write_simulated_log(key, episode, params, files)
    simulated, error, reason = compare_with_human(run_file, driver.period_s, human, params, contact_params)
    metrics = subject_metrics(episode, params, error)
    write_json(timing_path, timing(episode))
    filmstrip = write_filmstrip(key, episode, grabber, files)
    renderer = grabber.renderer if any(f is not None for _, f in episode.frames) else None
    write_json(files.metrics(key), metrics)
    write_json(files.details(key), subject_details(key, driver, episode, simulated, human, reason, filmstrip,
                                                   renderer, files))
    if params.figures:
        write_subject_figures(key, episode, params, files)
    print(f"fingertip {key}: rotation {metrics['rotation_rad']:.2f} rad, dropped {metrics['dropped']}, "
          f"pattern error vs human {error if error is None else round(error, 3)}; filmstrip: {filmstrip}"
          + (f" ({renderer})" if renderer else ""))
    return metrics


def _subject_job(args):
    return run_subject(*args)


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
    context.map(_subject_job, jobs, desc="fingertip")


def _placeholder_reason(path: Path) -> str | None:
    """Why the cpg stage left ``path`` without a network, None for a fitted network (or an
    unreadable file: read_network names the problem when the job reads it)."""
    from pipeline.contract import no_network_reason, read_json

    try:
        return no_network_reason(read_json(path))
    except InputError:
        return None


def _no_network(files, key: str, reason: str) -> None:
    write_placeholder(key, reason, files.metrics(key), files.details(key), files.contact_log(key),
                      files.simulation_figures(key), "fingertip")


def write_placeholder(key: str, reason: str, metrics: Path, details: Path, contact_log: Path, figures: Path,
                      stage: str) -> None:
    """A subject the cpg stage left without a network: its two declared files repeat the cpg
    placeholder (DVC needs them), and the outputs of an earlier simulation of it go, since they
    no longer hold (the fingertip and robot_hand stages' run folders alike)."""
    from pipeline.contract import write_no_network

    contact_log.unlink(missing_ok=True)
    for figure in figures.glob("*.png") if figures.is_dir() else ():
        figure.unlink()
    write_no_network(metrics, key, reason)
    write_no_network(details, key, reason)
    print(f"{stage} {key}: not simulated: {reason}", file=sys.stderr)
