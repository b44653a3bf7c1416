"""Stage ``disturbance``: the thesis' Ch. 5 disturbance test on the fingertip simulator (Figs. 5.8, 5.9).

An external vertical force (default 3.0 N, 30 times the object's weight) pushes the rotating
object from 25.0 s to 26.5 s; the same run is made with and without the force feedback S_i of
Eq. 5.4.  Writes ``derived/sim/disturbance.json`` (results.md: per run ``dropped``, the rotation
rate before, during and after the push, ``max_displacement_m``; beside them the fingers holding
the object, which contact fingers kept their command, the verdict on Fig. 5.8, and
``phase_map``: the same test with the push moved over one CPG cycle; ``undisturbed``: the run
with the feedback and no push, Figs. 5.6 and 5.7) and figures as Figs. 5.6–5.9.

The model and controller are the ``fingertip`` stage's except ``sweep_fraction``: each touching
finger's target reaches the end of its sweep after that fraction of the planned contact and
stands there ("the fingers motions are stopped at the desired position", line 882); and
``grip_law``: by default the rotating fingers' forces are Eqs. 6.5–6.7's at contacts sensed by
Appendix B from the fingertips' force/torque sensors (``sim.fingertip_model``).  "Halted"
compares the push window with the same window one CPG period earlier, since the rotation rate
changes over the cycle.  The network is the thesis' Table 5.1 constants on
``sim.matsuoka.CHAPTER5_STRUCTURE`` (the Fig. 5.1 reconstruction, which breaks the ring>index
rule: ``sim.fingertip_rotation.thesis_chapter5_network``) unless ``network`` names a fitted one.  What the test finds
and why: docs/disturbance.md (research/disturbance_sweep.py reproduces its numbers).  The measures
of each run and the Fig. 5.8 verdict are ``sim.disturbance_analysis``'s.

The 17 runs (8 onsets with and without the feedback, the undisturbed run) are two chains: until
its push acts a run is the undisturbed run of its feedback law, so each chain simulates that once
and branches each push off a copy of its state (``simulate_runs``), simulating each stretch once;
every number is the one a run from the start gives (tests/test_disturbance_branching.py).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from pipeline.contract import Files, write_json
from pipeline.errors import Defect, InputError
from pipeline.settings import AT_LEAST_ONE, FRACTION, NON_NEGATIVE, POSITIVE, Pair, Relation, Settings

from .disturbance_analysis import disturbance_summary, phase_map_row, thesis_fig_5_8
from .fingertip import Params as FingertipParams, read_network
from .fingertip_rotation import (CpgDriver, Disturbance, Episode, rotation_metrics, simulate_branches,
                                 simulate_rotation, thesis_chapter5_network)
from .fingertip_model import ControlGains, FeedbackLaw

RUNS = ("with_feedback", "without_feedback")
# The thesis' own networks (``disturbance.network``); any other name is a network the cpg stage fitted.
THESIS_NETWORKS = {"thesis_table5.1": "5.1", "thesis_fig5.2": "5.2"}


@dataclass(frozen=True)
class Params(Settings):
    force_n: float = 3.0
    start_s: float = 25.0
    end_s: float = 26.5
    duration_s: float = 40.0
    # "thesis_table5.1" (the network of the thesis' Ch. 5.3 simulation), "thesis_fig5.2",
    # or SUBJECT_CONDITION for a network fitted by the cpg stage.
    network: str = "thesis_table5.1"
    # Eq. 5.4: k_s and s_min (minus the upward fingertip force that counts as a disturbance).
    feedback_gain: float = FeedbackLaw.gain
    s_min_n: float = FeedbackLaw.s_min_n
    # Each touching finger's target reaches the end of its sweep after this fraction of
    # its planned contact and stands there (the fingertip stage's sweep_fraction, which
    # this replaces for these runs): "the fingers motions are stopped at the desired
    # position" (line 882), so a contact command held through the push halts the rotation.
    sweep_fraction: float = 0.25
    # How the rotating fingers hold the object (the fingertip stage's grip_law, which this replaces
    # for these runs): "eqs_6_5_to_6_7", the forces of Eqs. 6.5–6.7 at the contacts each fingertip's
    # force/torque sensor gives by Appendix B; "eq_5_7", the thesis' Ch. 5 grip.
    grip_law: str = "eqs_6_5_to_6_7"
    # The rotation rate before the push is measured over this many seconds before it.
    before_window_s: float = 5.0
    figure_window_s: tuple[float, float] = (20.0, 40.0)
    # disturbance.json's "phase_map": the same test with the push moved on by k/n of a CPG
    # period (k = 0 … n−1), since what the push does depends on the grasp it meets; 1: none.
    phase_map_onsets: int = 8
    figures: bool = True

    CONSTRAINTS = {"force_n": NON_NEGATIVE, "start_s": POSITIVE, "phase_map_onsets": AT_LEAST_ONE,
                   "before_window_s": POSITIVE, "figure_window_s": Pair(NON_NEGATIVE), "sweep_fraction": FRACTION,
                   "grip_law": ControlGains.CONSTRAINTS["grip_law"],
                   # Eq. 5.4's k_s and s_min, as FeedbackLaw takes them.
                   "feedback_gain": FeedbackLaw.CONSTRAINTS["gain"], "s_min_n": FeedbackLaw.CONSTRAINTS["s_min_n"]}
    RELATIONS = (Relation(("start_s", "end_s", "duration_s"), "start_s < end_s < duration_s", lambda a, b, c: a < b < c),
                 Relation(("before_window_s", "start_s"), "before_window_s <= start_s", lambda before, start: before <= start))

    @property
    def network_is_fitted(self) -> bool:
        """Whether ``network`` names one the cpg stage fits (derived/cpg/<network>.json)."""
        return self.network not in THESIS_NETWORKS

    def fingertip_for_disturbance(self, fingertip: FingertipParams) -> FingertipParams:
        """The fingertip stage's model and controller with this stage's sweep_fraction and grip_law."""
        return replace(fingertip, sweep_fraction=self.sweep_fraction, grip_law=self.grip_law)

    def feedback(self) -> FeedbackLaw:
        return FeedbackLaw(self.feedback_gain, self.s_min_n)

    def disturbance(self) -> Disturbance:
        return Disturbance((0.0, 0.0, self.force_n), self.start_s, self.end_s)


def _network(name: str, derived: Path, source: str = "params"):
    if name in THESIS_NETWORKS:
        return thesis_chapter5_network(THESIS_NETWORKS[name])
    path = Files(derived).network(name)
    if not path.exists():
        raise InputError(Defect(source, "disturbance.network", f"{name!r}: expected thesis_table5.1, thesis_fig5.2 "
                                                                 f"or a fitted network ({path} not found)"))
    return read_network(path)


def phase_map_pushes(params: Params, period_s: float) -> list[Params]:
    """The push moved on by k/n of the CPG period, k = 0 … n−1 (k = 0 is ``params`` itself); every
    run lasts as long after its push."""
    n = params.phase_map_onsets
    return [replace(params, start_s=params.start_s + k * period_s / n, end_s=params.end_s + k * period_s / n,
                    duration_s=params.duration_s + k * period_s / n) for k in range(n)]


def simulate_runs(network, runs: list[tuple[FeedbackLaw | None, Params]], fingertip: FingertipParams,
                  map_runs=map) -> list[Episode]:
    """The episode of each (feedback, push) of ``runs`` on ``push.fingertip_for_disturbance(fingertip)``,
    as ``_simulate`` gives it from the start (the same numbers to the bit), with what runs share
    simulated once: runs of one feedback law and one model differ only in their pushes, so each such
    group is one chain (``sim.fingertip_rotation.simulate_branches``: one run without a push, each
    pushed run a copy of it from its push on).  ``map_runs`` may be a context's parallel map (the
    chains side by side)."""
    groups: list[tuple[tuple, list[int]]] = []  # ((feedback, model), indices into runs)
    for i, (feedback, push) in enumerate(runs):
        key = (feedback, push.fingertip_for_disturbance(fingertip))
        for known, indices in groups:
            if known == key:
                indices.append(i)
                break
        else:
            groups.append((key, [i]))
    chains = [(network, feedback, model, [runs[i][1] for i in indices]) for (feedback, model), indices in groups]
    episodes: list[Episode | None] = [None] * len(runs)
    for (_, indices), chain in zip(groups, map_runs(_simulate_chain, chains)):
        for i, episode in zip(indices, chain):
            episodes[i] = episode
    return episodes


def simulate_pairs(network, pushes: list[Params], fingertip: FingertipParams, map_runs=map) -> list[dict[str, Episode]]:
    """Both runs (with and without the feedback) for each push, on ``push.fingertip_for_disturbance(fingertip)``
    (``simulate_runs``); ``map_runs`` may be a context's parallel map."""
    episodes = simulate_runs(network, _paired(pushes), fingertip, map_runs)
    return _pairs(episodes)


def _paired(pushes: list[Params]) -> list[tuple[FeedbackLaw | None, Params]]:
    """(feedback, push) of the runs of ``RUNS`` for each push, in that order."""
    return [(push.feedback() if name == "with_feedback" else None, push) for push in pushes for name in RUNS]


def _pairs(episodes: list[Episode]) -> list[dict[str, Episode]]:
    return [dict(zip(RUNS, episodes[i:i + len(RUNS)])) for i in range(0, len(episodes), len(RUNS))]


def simulate_pair(network, params: Params, fingertip: FingertipParams, map_runs=map) -> dict[str, Episode]:
    """Both runs of the one push ``params``."""
    return simulate_pairs(network, [params], fingertip, map_runs)[0]


def _push(params: Params) -> Disturbance | None:
    return params.disturbance() if params.force_n > 0 else None  # none: no push window on its figures


def _simulate(arguments) -> Episode:
    """One run from the start: (network, feedback, push, fingertip) -> episode (what ``simulate_runs``
    gives each run, by the long way)."""
    network, feedback, params, fingertip = arguments
    driver = CpgDriver(network, feedback, fingertip.control_dt_s)
    return simulate_rotation(driver, params.duration_s, fingertip.model_spec(), fingertip.gains(),
                             fingertip.control_dt_s, fingertip.settle_s, _push(params))


def _simulate_chain(arguments) -> list[Episode]:
    """The runs of one feedback law and model, (network, feedback, fingertip, pushes) -> their episodes."""
    network, feedback, fingertip, pushes = arguments
    driver = CpgDriver(network, feedback, fingertip.control_dt_s)
    return simulate_branches(driver, [(push.duration_s, _push(push)) for push in pushes], fingertip.model_spec(),
                             fingertip.gains(), fingertip.control_dt_s, fingertip.settle_s)


def undisturbed_push(params: Params) -> Params:
    """The same run without the push (thesis Figs. 5.6, 5.7), the feedback on."""
    return replace(params, force_n=0.0)


def write_outputs(episodes: dict[str, Episode], params: Params, fingertip: FingertipParams, derived: Path,
                  map_function=map, later_onsets: list[tuple[Params, dict[str, Episode]]] = (),
                  undisturbed: Episode | None = None) -> dict:
    """derived/sim/disturbance.json (results.md) and the figures under derived/disturbance/figures
    (apart from derived/sim/<subject>_<condition>/, which the fingertip stage owns); returns the JSON content.
    ``later_onsets``: (push, runs) of ``phase_map_pushes`` after the first, which ``episodes`` is;
    ``undisturbed``: the run without the push (``undisturbed_push``), as Figs. 5.6 and 5.7.
    ``map_function`` may be a context's parallel map (the figures are drawn side by side)."""
    from pipeline.atomic import write_folder
    from pipeline.stage import draw_figures

    files = Files(derived)

    touch_threshold = fingertip.gains().touch_threshold_n
    period = episodes["with_feedback"].period_s
    cycle_start_finger = episodes["with_feedback"].cycle_start_finger

    def summaries(pair, push):
        return {name: disturbance_summary(episode, push, fingertip.drop_distance_m, touch_threshold)
                for name, episode in pair.items()}

    result = summaries(episodes, params)
    result["settings"] = {"network": params.network, "force_n": params.force_n, "start_s": params.start_s,
                          "end_s": params.end_s, "duration_s": params.duration_s,
                          "feedback_gain": params.feedback_gain, "s_min_n": params.s_min_n,
                          "sweep_fraction": params.sweep_fraction, "grip_law": params.grip_law,
                          "cycle_start_finger": cycle_start_finger,
                          "period_s": round(episodes["with_feedback"].period_s, 9)}
    result["thesis_fig_5_8"] = thesis_fig_5_8(result["with_feedback"])
    if undisturbed is not None:
        metrics = rotation_metrics(undisturbed, fingertip.drop_distance_m)
        result["undisturbed"] = {**{k: round(metrics[k], 9) if isinstance(metrics[k], float) else metrics[k]
                                    for k in ("rotation_rad", "rotation_rad_per_cycle", "dropped", "max_tilt_rad")},
                                 "max_displacement_m": round(float(undisturbed.displacement.max()), 9),
                                 "force_feedback": True}
    if later_onsets:
        rows = [phase_map_row(summaries(pair, push), push, pair["with_feedback"].cycle_starts_s)
                for push, pair in [(params, episodes), *later_onsets]]
        result["phase_map"] = {"onsets": len(rows), "reproduced": sum(r["reproduced"] for r in rows),
                               "dropped_with_feedback": sum(r["with_feedback_dropped"] for r in rows),
                               "dropped_without_feedback": sum(r["without_feedback_dropped"] for r in rows),
                               "rows": rows}
    write_json(files.disturbance, result)
    if params.figures:
        from .fingertip_figures import neural_sensor_figure, phase_map_figure, rotation_figure

        label = f"{params.force_n:g} N push {params.start_s:g}–{params.end_s:g} s"
        figures = {"disturbance_rotation.png": partial(
            rotation_figure, {"with feedback": episodes["with_feedback"], "without feedback": episodes["without_feedback"]},
            label)}
        for name, episode in episodes.items():
            figures[f"disturbance_neural_{name}.png"] = partial(
                neural_sensor_figure, episode, params.figure_window_s, f"{label}, {name.replace('_', ' ')}")
        if undisturbed is not None:
            figures["undisturbed_rotation_fig_5_6.png"] = partial(
                rotation_figure, {"with feedback": undisturbed}, f"no push, network {params.network}")
            figures["undisturbed_neural_fig_5_7.png"] = partial(
                neural_sensor_figure, undisturbed, params.figure_window_s, f"no push, network {params.network}")
        if "phase_map" in result:
            figures["disturbance_phase_map.png"] = partial(
                phase_map_figure, result["phase_map"]["rows"], period, cycle_start_finger,
                f"{params.force_n:g} N for {params.end_s - params.start_s:g} s, network {params.network}")
        write_folder(files.figures("disturbance"), draw_figures(figures, map_function))
    return result


def run(context, only=None) -> None:
    params = context.stage_params("disturbance", Params)
    fingertip = context.stage_params("fingertip", FingertipParams)
    network = _network(params.network, context.derived, context.params_source)
    try:
        period = CpgDriver(network, None, fingertip.control_dt_s).period_s
    except ValueError as error:  # e.g. a fitted network that does not oscillate
        raise InputError(Defect(context.params_source, "disturbance.network", f"{params.network}: {error}")) from None
    pushes = phase_map_pushes(params, period)
    # Every run of the test, the undisturbed one last: two chains (with and without the feedback).
    *paired, undisturbed = simulate_runs(network, _paired(pushes) + [(params.feedback(), undisturbed_push(params))],
                                         fingertip, context.map)
    episodes, *later = _pairs(paired)
    result = write_outputs(episodes, params, fingertip, context.derived, context.map, list(zip(pushes[1:], later)),
                           undisturbed)
    for name in RUNS:
        r = result[name]
        print(f"disturbance {name}: rotation rate {r['rotation_rate_before_rad_s']:.3f} / "
              f"{r['rotation_rate_during_rad_s']:.3f} / {r['rotation_rate_after_rad_s']:.3f} rad/s "
              f"(before / during / after), dropped {r['dropped']}, fingers in contact "
              f"{r['fingers_in_contact_before']:.2f} before, {r['fingers_in_contact_during']:.2f} during the push")
    verdict = "reproduced" if result["thesis_fig_5_8"]["reproduced"] else "not reproduced"
    line = f"disturbance: thesis Fig. 5.8 {verdict} at {params.start_s:g} s"
    if "phase_map" in result:
        pm = result["phase_map"]
        line += (f"; over {pm['onsets']} push onsets in one cycle: reproduced at {pm['reproduced']}, object lost at "
                 f"{pm['dropped_with_feedback']} with the feedback and {pm['dropped_without_feedback']} without")
    calm = result["undisturbed"]
    print(line + f"; without a push (Figs. 5.6, 5.7): {calm['rotation_rad_per_cycle']:.2f} rad per cycle, "
                 f"dropped {calm['dropped']}")
