"""Stage ``robot_hand``: each subject's fitted network rotating the fingertip stage's cylinder on robot hands.

The fingertip stage's run (its model, feedback and analysis settings, ``sim.fingertip.Params``)
with a described hand in place of the four free fingertips (``sim.hands.scene`` mounts it,
``sim.hands.rotation`` drives it with that hand's ``HandControl``), for every hand of
``hands`` and every fitted network.  Per run, in ``derived/robot_hand/<hand>/<subject>_<condition>/``:
``metrics.json`` (the fingertip stage's keys, plus ``rotation_rate_rad_s``: rotation_rad over the
time after the first grasp), ``details.json`` (period, mount, the hand's control settings and departures, the
simulated and human patterns), ``fsr.mcap`` (the tip touch sensors as a rotate run, analysed
by the contact stage's own code for the pattern error) and ``figures/filmstrip.png``.  The
report lays them beside the human pattern and the idealised fingertips.  Items are
``<hand>/<subject>_<condition>``.
"""
from __future__ import annotations

import dataclasses
import functools
import sys
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import Defect, InputError
from pipeline.settings import NON_NEGATIVE, POSITIVE, Each, Options, Settings, optional

from . import physics_util
from .fingertip import Params as FingertipParams, compare_with_human, read_network, write_placeholder
from .fingertip_model import FINGERS
from .fingertip_rotation import CpgDriver, rotation_metrics, timing

TIMINGS = Path("timings") / "robot_hand"


@dataclass(frozen=True)
class HandSetup:
    """What the stage needs of one hand: fresh ``Hand``s, its control, its mount (None: found by
    ``sim.hands.scene.place_hand``), the pose its inverse kinematics starts from, and the tip radius
    the contact circle is drawn with (None: the mean of its Ch. 5 fingers' tips)."""

    factory: object
    control: object
    mount: tuple[float, float, float] | None = None
    start_pose: tuple = ()
    tip_radius_mm: float | None = None


def _allegro() -> HandSetup:
    from .hands.allegro import ALLEGRO_RIGHT
    from .hands.rotation import HandControl
    from .hands.scene import described_hand

    return HandSetup(described_hand(ALLEGRO_RIGHT), HandControl())


def _shadow() -> HandSetup:
    from .hands import load_hand
    from .hands.shadow import SHADOW_CONTROL, SHADOW_MOUNT_M, SHADOW_RIGHT, SHADOW_START_POSE, shadow_root

    # 7.05 mm, its fingers' capsules (the thumb's is 9.18): the radius its mount was found with.
    return HandSetup(lambda: load_hand(SHADOW_RIGHT, root=shadow_root()), SHADOW_CONTROL, SHADOW_MOUNT_M,
                     SHADOW_START_POSE, tip_radius_mm=7.05)


# name -> () -> its HandSetup
HANDS = {"allegro_right": _allegro, "shadow_right": _shadow}


@dataclass(frozen=True)
class Params(Settings):
    # The hands each fitted network drives (HANDS: allegro_right, shadow_right).  The Shadow is not
    # in the default: it holds the cylinder but turns it less than π in 60 s (research/shadow_rotation.py).
    hands: tuple[str, ...] = ("allegro_right",)
    # Simulated seconds per run (the fingertip stage's 60 s).
    duration_s: float = 60.0
    filmstrip_frames: int = 6
    # The touch threshold written into the simulated log (fingertip's: 0.1 N).  None: the contact
    # stage's data-driven two-level rule.  A robot hand's released tips graze the object (Allegro:
    # release levels of 0.1-0.25 N), so a fixed 0.1 N sees no release.
    fsr_threshold_n: float | None = None

    CONSTRAINTS = {"hands": Each(Options(tuple(HANDS))), "duration_s": POSITIVE, "filmstrip_frames": NON_NEGATIVE,
                   "fsr_threshold_n": optional(POSITIVE)}


@functools.lru_cache(maxsize=None)
def hand_setup(hand: str, spec) -> tuple[HandSetup, tuple[float, float, float]]:
    """(the hand's setup, its mount under ``spec``'s cylinder); the mount search (``place_hand``)
    runs once per process and hand."""
    from .hands.scene import place_hand

    setup = HANDS[hand]()
    mount = setup.mount or place_hand(setup.factory, spec, setup.control.finger_sweep_rad)
    return setup, mount


@functools.lru_cache(maxsize=None)
def _tip_radius_mm(hand: str) -> float:
    """The hand's setup's tip radius, else the mean of its Ch. 5 fingers' tip radii (mm)."""
    from .hands import HandPhysics

    setup = HANDS[hand]()
    if setup.tip_radius_mm is not None:
        return setup.tip_radius_mm
    physics = HandPhysics.from_hand(setup.factory())
    return round(1e3 * sum(physics.tip_radius(role) for role in FINGERS) / len(FINGERS), 6)


def model_spec(hand: str, fingertip: FingertipParams):
    """The fingertip stage's model with this hand's tip radius."""
    return dataclasses.replace(fingertip.model_spec(), tip_radius_mm=_tip_radius_mm(hand))


def run_one(hand: str, key: str, network_path: Path, human, params: Params, fingertip: FingertipParams,
            contact_params, files, timing_path: Path) -> dict:
    """One network on one hand: its folder's files; returns metrics.json's content."""
    from pipeline.atomic import write_bytes, write_json

    from .hands.rotation import simulate_hand_rotation
    from .hands.scene import HandScenePhysics
    from .render import FrameGrabber, filmstrip_png

    spec = model_spec(hand, fingertip)
    setup, mount = hand_setup(hand, spec)
    factory, control = setup.factory, setup.control
    network = read_network(network_path)
    try:
        driver = CpgDriver(network, fingertip.feedback_law(), control.control_dt_s)
    except ValueError as exc:
        raise InputError(Defect(str(network_path), "network", str(exc))) from None
    grabber = FrameGrabber() if params.filmstrip_frames else None
    start = max(fingertip.settle_s, 0.5 * params.duration_s - 0.5 * driver.period_s)
    frame_times = [start + driver.period_s * k / params.filmstrip_frames for k in range(params.filmstrip_frames)]
    physics = HandScenePhysics.of(factory, spec, mount)
    episode = simulate_hand_rotation(driver, params.duration_s, physics, control, fingertip.gains(), setup.start_pose,
                                     settle_s=fingertip.settle_s, renderer=grabber, frame_times_s=frame_times)
    figures = files.robot_hand_figures(hand, key)
    figures.mkdir(parents=True, exist_ok=True)
    subject, condition = key.split("_", 1)
    run_file = physics_util.write_contact_log(
        files.robot_hand_contact_log(hand, key), subject, condition, episode.touch, 1.0 / control.control_dt_s, FINGERS,
        spec.object_diameter_mm, params.fsr_threshold_n, {"source": f"fingergait robot_hand simulation ({hand})"},
        encoding=fingertip.log_encoding)
    simulated, error, reason = compare_with_human(run_file, driver.period_s, human, fingertip, contact_params)
    metrics = {**rotation_metrics(episode, fingertip.drop_distance_m), "pattern_error_vs_human": error,
               "force_feedback": fingertip.feedback}
    metrics["rotation_rate_rad_s"] = metrics["rotation_rad"] / (episode.duration_s - episode.settle_s)
    metrics = {k: (round(v, 9) if isinstance(v, float) else v) for k, v in metrics.items()}
    frames = [(t, f) for t, f in episode.frames if f is not None]
    if frames:
        write_bytes(figures / "filmstrip.png", filmstrip_png(frames, f"{key} on {hand}: one CPG cycle"))
    write_json(timing_path, timing(episode))
    write_json(files.robot_hand_metrics(hand, key), metrics)
    write_json(files.robot_hand_details(hand, key), {
        "hand": hand, "period_s": round(driver.period_s, 9), "mount_m": [round(v, 9) for v in mount],
        "tip_radius_mm": spec.tip_radius_mm, "hand_control": dataclasses.asdict(control),
        "hand_notes": list(physics.hand.description.notes),
        "rotation_direction": "counter-clockwise" if episode.rotation_direction > 0 else "clockwise",
        "max_displacement_m": round(float(episode.displacement.max()), 9),
        "simulated_pattern": simulated.to_json() if simulated is not None else None,
        "human_pattern": human.to_json() if human is not None else None, "pattern_error_note": reason,
        "contact_log": files.robot_hand_contact_log(hand, key).name,
        "filmstrip": (figures / "filmstrip.png").relative_to(files.robot_hand(hand, key)).as_posix() if frames
        else "not rendered",
        "filmstrip_renderer": grabber.renderer if frames else None})
    print(f"robot_hand {hand}/{key}: rotation {metrics['rotation_rad']:.2f} rad, dropped {metrics['dropped']}, "
          f"pattern error vs human {error if error is None else round(error, 3)}")
    return metrics


def _job(args):
    return run_one(*args)


def run(context, only=None) -> None:
    from pipeline.contract import no_network_reason, read_json, read_pattern_rows
    from pipeline.pattern import pattern_from_rows
    from pipeline.settings import ContactParams

    params = context.stage_params("robot_hand", Params)
    fingertip = context.stage_params("fingertip", FingertipParams)
    contact_params = context.stage_params("contact", ContactParams)
    if params.duration_s <= fingertip.settle_s:
        raise InputError(Defect(str(context.params_source), "robot_hand.duration_s",
                                f"{params.duration_s:g} s: expected more than fingertip.settle_s "
                                f"({fingertip.settle_s:g} s), the first grasp"))
    files = context.files
    networks = files.networks()
    items = {f"{hand}/{key}": (hand, key) for hand in params.hands for key in networks}
    if only:
        unknown = sorted(set(only) - set(items))
        if unknown:
            raise InputError([Defect("robot_hand", item, f"expected HAND/SUBJECT_CONDITION of a cpg network "
                                                         f"(have: {', '.join(items) or 'none'})") for item in unknown])
        items = {item: items[item] for item in only}
    if not items:
        print(f"robot_hand: no fitted networks in {files.stage_folder('cpg')}: nothing to simulate", file=sys.stderr)
        return
    jobs = []
    for hand, key in items.values():
        figures = files.robot_hand_figures(hand, key)
        figures.mkdir(parents=True, exist_ok=True)  # a declared DVC output, even empty
        reason = no_network_reason(read_json(networks[key]))
        if reason is not None:  # the cpg stage's placeholder: the declared files say the same
            write_placeholder(key, reason, files.robot_hand_metrics(hand, key), files.robot_hand_details(hand, key),
                              files.robot_hand_contact_log(hand, key), figures, f"robot_hand {hand}")
            continue
        human = pattern_from_rows(read_pattern_rows(files.pattern(key)).to_dict("records"))
        jobs.append((hand, key, networks[key], human, params, fingertip, contact_params, files,
                     context.out / TIMINGS / f"{hand}_{key}.json"))
    context.map(_job, jobs, desc="robot_hand")
