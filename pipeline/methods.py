"""The Methods text: paragraphs generated from the settings a run actually used, ready to paste.

Sources, later ones winning: each stage's parameters as the run saw them
(params file over defaults, from provenance) and the settings the stage itself
recorded (``contract.Files.recorded_settings``: what it really applied, e.g. the
EMG filter's design), a JSON object, nested or flat.  The stages record settings, never
prose: every paragraph is written here.  Each setting is read by the one key its stage
writes, found at any depth, so a stage may group them.

EMG filtering is described as the ISEK reporting list asks (Merletti & Di
Torino 1999; Stegeman & Hermens): filter type, order, cut-offs and direction
(a forward-backward filter doubles the effective order), rectification,
smoothing, sampling rate.  Every sentence whose settings are absent is left
out rather than guessed.  The full settings table is kept beside the text.
"""
from __future__ import annotations

import json
from pathlib import Path

from .contract import Files, read_json
from .errors import InputError

TITLES = {"validate": "Data and quality control", "grasp": "Grip force and EMG (grasp-and-lift)",
          "contact": "Fingertip contact patterns", "cpg": "CPG fitting",
          "fingertip": "Fingertip simulation", "disturbance": "Disturbance test",
          "size_sweep": "Four-finger hand: object-size sweep"}
_MISSING = object()


def flatten(value, prefix: str = "") -> dict:
    """Nested settings as {"a.b": leaf}; lists of scalars stay one value."""
    if isinstance(value, dict):
        out = {}
        for key in sorted(value, key=str):
            out.update(flatten(value[key], f"{prefix}{key}."))
        return out
    return {prefix[:-1]: value}


def find(settings: dict, name: str, default=_MISSING):
    """The value of key ``name`` at any depth of ``settings`` (the shallowest), else ``default`` (None)."""
    flat = flatten(settings)
    hits = sorted((k for k in flat if k == name or k.endswith("." + name)), key=lambda k: k.count("."))
    if hits:
        return flat[hits[0]]
    return None if default is _MISSING else default


def _num(value, unit: str = "") -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, (int, float)):
        return f"{value:g}{(' ' + unit) if unit else ''}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_num(v) for v in value) + ((" " + unit) if unit else "")
    return f"{value}{(' ' + unit) if unit else ''}"


def _range(values, unit: str) -> str:
    values = sorted(set(values))
    if len(values) == 1:
        return _num(values[0], unit)
    return f"{_num(values[0])}–{_num(values[-1], unit)}"


def _list(items) -> str:
    items = [str(i) for i in items]
    if len(items) <= 2:
        return " and ".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def read_stage_settings(derived: Path, stage: str) -> dict:
    """The settings the stage recorded ({} when it records none, has not run, or the file is unreadable:
    the report notes an unreadable file where it shows it)."""
    source = Files(derived).recorded_settings(stage)
    if source is None or not source[0].is_file():
        return {}
    try:
        value = read_json(source[0])
    except InputError:
        return {}
    value = value.get(source[1]) if source[1] is not None and isinstance(value, dict) else value
    return value if isinstance(value, dict) else {}


# --------------------------------------------------------------------------- sentences per stage


def validate_text(s: dict, facts: dict) -> list[str]:
    out = []
    for task, what in (("grasp", "grasp-and-lift"), ("rotate", "in-hand rotation")):
        if facts.get(f"{task}_runs"):
            conditions = facts.get(f"{task}_conditions", [])
            out.append(f"{facts[f'{task}_subjects']} participants contributed {facts[f'{task}_runs']} {what} runs"
                       + (f" (conditions: {_list(conditions)})" if conditions else "") + ".")
    rates = []
    for topic, what in (("force", "force–torque"), ("emg", "surface EMG"), ("fsr", "fingertip FSR")):
        if facts.get(f"{topic}_rate_hz"):
            rates.append(f"{what} at {_range(facts[f'{topic}_rate_hz'], 'Hz')}")
    if rates:
        out.append("Signals were sampled as follows: " + "; ".join(rates) + ".")
    if out:
        strict = find(s, "strict")
        out.append("Every run was checked against the raw-data contract; "
                   + ("runs with any data defect were refused." if strict else
                      "gaps and non-finite samples were marked missing, and every trial or cycle touching them was excluded."))
    return out


def grasp_facts(facts: dict) -> list[str]:
    muscles, rate, units = facts.get("muscles"), facts.get("emg_rate_hz"), facts.get("emg_units")
    if not muscles:
        return []
    out = [f"Surface EMG of {_list(muscles)} was recorded" + (f" at {_range(rate, 'Hz')}." if rate else ".")]
    if units:
        # ISEK asks whether and how amplitudes were normalized: here they are not.
        out.append(f"Processed EMG amplitudes are reported in {_list(units)}, without normalization.")
    return out


def grasp_text(s: dict, facts: dict) -> list[str]:
    out = []
    chain = find(s, "chain")
    order = find(s, "design_order")
    effective = find(s, "effective_order")
    if effective is None and isinstance(order, int):
        effective = 2 * order
    direction = (f"applied forward and backward (zero phase; design order {_num(order)}, effective order {_num(effective)})"
                 if order is not None else "applied forward and backward (zero phase)")
    remove_dc = find(s, "remove_dc")
    dc = "After removal of the DC offset (segment mean), the" if remove_dc else "The"
    if chain == "thesis":
        cutoff = find(s, "thesis_lowpass_hz")
        out.append(f"{dc} raw EMG was low-pass filtered with a Butterworth filter"
                   + (f" at {_num(cutoff, 'Hz')}" if cutoff is not None else "")
                   + f", {direction}, and then full-wave rectified, as in Kurita's Ch. 3.3.3.")
    elif chain == "seniam":
        band = find(s, "seniam_band_hz")
        envelope = find(s, "seniam_envelope_hz")
        band_text = f" {_num(band[0])}–{_num(band[1], 'Hz')}" if isinstance(band, (list, tuple)) and len(band) == 2 else ""
        out.append(f"{dc} raw EMG was band-pass filtered with a Butterworth filter{band_text}, {direction}, full-wave "
                   "rectified and smoothed with a Butterworth low-pass"
                   + (f" at {_num(envelope, 'Hz')}" if envelope is not None else "") + " of the same order and direction.")
    if chain in ("thesis", "seniam"):
        out.append("Each stretch of finite samples was filtered separately so that missing samples could not spread "
                   "into neighbouring trials.")
    on = find(s, "contact_threshold_n")
    off = find(s, "release_threshold_n")
    if on is not None:
        text = (f"Grip force was the absolute value of the force component normal to the grip surface, with its baseline "
                f"removed; contact onset was the first sample at which it exceeded {_num(on, 'N')} above baseline")
        if off is not None:
            text += f", and release where it fell below {_num(off, 'N')} (hysteresis)"
        min_contact, min_release = find(s, "min_contact_s"), find(s, "min_release_s")
        if min_contact is not None and min_release is not None:
            text += (f"; contacts shorter than {_num(min_contact, 's')} were discarded and releases shorter than "
                     f"{_num(min_release, 's')} bridged, so that each contact episode counted as one grasp")
        out.append(text + ".")
    window = find(s, "precontact_window_s")
    if window is not None:
        text = f"Pre-contact activity was the mean processed EMG over the {_num(window, 's')} before contact onset"
        if facts.get("precontact_rows"):
            text += (f" ({facts['grasps']} grasps; {facts['excluded_rows']} of {facts['precontact_rows']} "
                     "grasp × muscle values excluded)")
        level, run = find(s, "saturation_level"), find(s, "saturation_min_samples")
        saturation = (f" (|EMG| ≥ {_num(level)})" if level is not None else
                      f" (at least {_num(run)} consecutive samples at the channel's extreme value)" if run is not None else "")
        out.append(text + "; trials whose window began before the recording, contained missing samples or reached "
                          f"saturation{saturation} were excluded.")
    adjust = find(s, "adjust")
    masses = facts.get("masses_g")
    if adjust is not None or masses:
        adjust_name = {"bonferroni": "Bonferroni", "holm": "Holm"}.get(str(adjust).lower(), str(adjust or "Bonferroni"))
        out.append("For each participant, condition and muscle, pre-contact activity was compared across object masses"
                   + (f" ({_list(_num(m) for m in masses)} g)" if masses else "")
                   + " by one-way ANOVA followed by pairwise t tests on the pooled ANOVA error mean square "
                     f"(t = (mean_a − mean_b) / √(MSe (1/n_a + 1/n_b)), df = N − k, two-sided), {adjust_name}-adjusted "
                     "within each family of pairs; ** marks p < 0.01 and * p < 0.05 (Kurita, Appendix A).")
    if masses:
        out.append("Across participants, a linear mixed model (value ~ mass × condition, random intercept per "
                   "participant, REML, Wald z tests) was fitted to the non-excluded trials.")
    return out


def contact_facts(facts: dict) -> list[str]:
    fingers, rate = facts.get("fingers"), facts.get("fsr_rate_hz")
    if not fingers and not rate:
        return []
    return ["Force-sensing resistors" + (f" on the {_list(fingers)} fingertips" if fingers else " on the fingertips")
            + (f" were sampled at {_range(rate, 'Hz')}." if rate else " recorded contact.")]


def contact_text(s: dict, facts: dict) -> list[str]:
    out = []
    fraction, hysteresis = find(s, "level_fraction"), find(s, "hysteresis")
    if fraction is not None:
        text = ("Each channel was binarized into touch and release with the recording's own threshold where given, "
                "otherwise with a per-channel two-level rule (sliding median touch and release levels"
                + (f" over {_num(find(s, 'level_window_s'), 's')}" if find(s, "level_window_s") is not None else "")
                + f"; touch above {_num(fraction)} of the span above the release level")
        if hysteresis is not None:
            text += f", with a hysteresis of ±{_num(hysteresis)} of the span"
        text += ")"
        touch, release = find(s, "min_touch_s"), find(s, "min_release_s")
        if touch is not None and release is not None:
            text += (f"; releases shorter than {_num(release, 's')} were bridged and touches shorter than "
                     f"{_num(touch, 's')} dropped")
        out.append(text + ".")
    reference = find(s, "reference_channel")
    low, high = find(s, "min_cycle_s"), find(s, "max_cycle_s")
    if reference is not None:
        text = f"Cycles were cut at the touch onsets of the {reference}; incomplete first and last cycles were discarded"
        if low is not None and high is not None:
            text += f", and cycles lasting {_num(low)}–{_num(high, 's')} were kept"
        if facts.get("cycles"):
            text += f" ({facts['cycles_kept']} of {facts['cycles']})"
        out.append(text + ".")
    period = find(s, "target_period_s")
    if period is not None:
        out.append(f"Kept cycles were resampled linearly to {_num(period, 's')}, averaged and binarized again at "
                   "0.5 to give each participant's typical "
                   "contact pattern (Kurita, Ch. 4.2.3); duty factors, circular mean and spread of touch-onset phases and "
                   "the switching sequence of contact sets were derived from it.")
    tolerance = find(s, "rule_tolerance")
    if tolerance is not None:
        out.append(f"A touch and a release were taken to coincide when within {_num(tolerance)} of the cycle.")
    return out


def cpg_text(s: dict, facts: dict) -> list[str]:
    out = ["Each typical pattern was fitted by a Matsuoka oscillator network with one neuron per finger "
           "(τ u̇_i = −u_i − Σ_j a_ij y_j − β v_i + u0, τ′ v̇_i = −v_i + y_i, y_i = max(0, u_i); weights a_ij ≥ 0, "
           "mutual inhibition), a finger touching while its neuron's output is positive (Kurita, Ch. 5)."]
    optimizers = facts.get("cpg_optimizers") or []
    names = {"cma-es": "CMA-ES (the cma package)", "cma": "CMA-ES (the cma package)",
             "differential_evolution": "differential evolution (scipy)"}
    search = []
    ratio, beta, weight_max = find(s, "tau_prime_ratio_range"), find(s, "beta_range"), find(s, "weight_max")
    if isinstance(ratio, (list, tuple)) and len(ratio) == 2:
        search.append(f"τ′/τ in {_num(ratio[0])}–{_num(ratio[1])} (log-uniform)")
    if isinstance(beta, (list, tuple)) and len(beta) == 2:
        search.append(f"β in {_num(beta[0])}–{_num(beta[1])}")
    if weight_max is not None:
        search.append(f"0 ≤ a_ij ≤ {_num(weight_max)}" + ("" if find(s, "self_inhibition", default=True) else ", a_ii = 0"))
    if optimizers or search:
        text = ("The parameters were found with " + _list(names.get(str(o).lower(), str(o)) for o in optimizers)
                if optimizers else "The parameters were found by global optimization")
        details = []
        if find(s, "population") is not None:
            details.append(f"population {_num(find(s, 'population'))}")
        if find(s, "generations") is not None:
            details.append(f"at most {_num(find(s, 'generations'))} generations")
        if find(s, "seed") is not None:
            details.append(f"seed {_num(find(s, 'seed'))}")
        if details:
            text += " (" + ", ".join(details) + ")"
        if search:
            text += " over " + "; ".join(search)
        text += (", minimizing the pattern error (the fraction of the cycle, summed over fingers, where network and "
                 "human patterns differ)")
        if find(s, "period_weight") is not None:
            text += f" plus {_num(find(s, 'period_weight'))} × the log period mismatch between initial states"
        out.append(text + ".")
    steps, horizon, record = find(s, "steps_per_tau"), find(s, "horizon_tau"), find(s, "record_tau")
    if steps is not None:
        out.append(f"Networks were integrated with fixed-step fourth-order Runge–Kutta, {_num(steps)} steps per τ"
                   + (f", for {_num(horizon)} τ" if horizon is not None else "")
                   + (f" of which the last {_num(record)} τ were analysed" if record is not None else "")
                   + "; period and pattern were measured on the steady oscillation, and the network was time-scaled "
                     "to the human period (scaling τ and τ′ together scales the period).")
    fit_starts, check_starts, tolerance = find(s, "fit_starts"), find(s, "check_starts"), find(s, "start_tolerance")
    if check_starts is not None:
        out.append((f"Each candidate was scored from {_num(fit_starts)} initial states (the worst counted); " if fit_starts is not None else "")
                   + f"the result had to reach its pattern from {_num(check_starts)} generic initial states"
                   + (f" within a pattern error of {_num(tolerance)}" if tolerance is not None else "") + ".")
    return out


def _setting_list(pairs) -> list[str]:
    return [fmt.format(_num(value)) for value, fmt in pairs if value is not None]


def fingertip_text(s: dict, facts: dict) -> list[str]:
    if not s:
        return []
    parts = _setting_list([
        (find(s, "object_diameter_mm"), "diameter {} mm"), (find(s, "object_mass_kg"), "mass {} kg"),
        (find(s, "gravity_m_s2"), "gravity {} m/s²"), (find(s, "friction"), "fingertip friction coefficient {}"),
        (find(s, "torsional_friction_m"), "torsional friction length {} m (soft contact, condim 6)")])
    text = ("Each fitted network drove four force-controlled fingertips holding a cylinder in MuJoCo "
            f"{facts.get('mujoco_version', '')} through dm_control".replace("  ", " ")
            + (" (" + ", ".join(parts) + ")" if parts else ""))
    out = [text + ", with the approach, rotation, release and return motions of Kurita's Eqs. 5.5–5.8 started by "
                  "the neurons' outputs (contact command where y_i rises above 0, return where it falls back to 0)."]
    feedback = find(s, "feedback")
    if feedback is not None:
        out.append("The fingertip force feedback of Eq. 5.4 was " + ("on" if feedback else "off") + ".")
    timing = _setting_list([(find(s, "control_dt_s"), "sensors, CPG and force laws were updated every {} s"),
                            (find(s, "settle_s"), "the fingertips first grasped the object together for {} s"),
                            (find(s, "duration_s"), "each run lasted {} s of simulated time")])
    if timing:
        out.append("Physics ran at a 1 ms step; " + "; ".join(timing) + ".")
    sweep, drop = find(s, "finger_sweep_rad"), find(s, "drop_distance_m")
    if sweep is not None:
        out.append(f"The finger touching longest swept {_num(sweep)} rad per contact"
                   + (f", and the object counted as dropped once its centre strayed {_num(drop, 'm')} from its "
                      "target" if drop is not None else "") + ".")
    threshold, tolerance = find(s, "fsr_threshold_n"), find(s, "cycle_tolerance")
    out.append("The simulated fingertip contacts were written as a contact log"
               + (f" (touch threshold {_num(threshold, 'N')})" if threshold is not None else "")
               + " and analysed by the same contact stage as the human recordings"
               + (f", keeping cycles within ±{_num(100 * tolerance)} % of the network's period" if tolerance is not None else "")
               + "; pattern_error_vs_human is the fraction of the cycle, summed over fingers, where simulated and "
                 "human typical patterns differ.")
    return out


def disturbance_text(s: dict, facts: dict) -> list[str]:
    if not s:
        return []
    force, start, end = find(s, "force_n"), find(s, "start_s"), find(s, "end_s")
    text = "A vertical external force" + (f" of {_num(force, 'N')}" if force is not None else "")
    text += (f" was applied to the object from {_num(start)} to {_num(end, 's')}" if start is not None and end is not None
             else " was applied to the object")
    network = find(s, "network")
    if network is not None:
        text += f" during rotation driven by the network {network}"
    text += ", once with and once without the force feedback S_i = −k_s·max(0, s_zi + s_min) of Eq. 5.4"
    gain, s_min = find(s, "feedback_gain"), find(s, "s_min_n")
    if gain is not None:
        text += f" (k_s = {_num(gain)}" + (f", s_min = {_num(s_min, 'N')}" if s_min is not None else "") + ")"
    before = find(s, "before_window_s")
    text += (" (Kurita, Fig. 5.8); rotation rates were measured "
             + (f"over the {_num(before, 's')} before the push, " if before is not None else "before, ")
             + "during and after it, and the rate during it against that of the same window one CPG period "
               "earlier where the run had one.")
    sweep, onsets = find(s, "sweep_fraction"), find(s, "phase_map_onsets")
    extra = []
    if sweep is not None:
        extra.append(f"Each touching fingertip's target reached the end of its sweep after {_num(sweep)} of its "
                     "planned contact and stood there until the return command.")
    law = find(s, "grip_law")
    if law == "eqs_6_5_to_6_7":
        extra.append("The rotating fingertips' forces gave the object the net wrench of their position laws inside "
                     "linearised friction cones with the least total normal force (Eqs. 6.5–6.7), at contact points "
                     "sensed from each fingertip's 6-axis force/torque sensor (Appendix B, as on the thesis' Ch. 6 "
                     "hand; of its Ch. 5 rig the thesis says only \"a force sensor on a fingertip\").")
    elif law == "eq_5_7":
        extra.append("The rotating fingertips gripped with the least force that kept each inside its friction cone "
                     "(Eq. 5.7).")
    if onsets is not None and onsets > 1:
        extra.append(f"The test was repeated with the push started at {_num(onsets)} onsets spread over one CPG cycle.")
    return [" ".join([text, *extra])]


def size_sweep_text(s: dict, facts: dict) -> list[str]:
    if not s:
        return []
    rotate, lift = find(s, "rotate_diameters_mm"), find(s, "lift_diameters_mm")
    text = ("A four-finger hand with three joints per finger (joint ranges of Kurita's Table 6.2), facing down "
            "to rotate and slide and facing up to lift, was driven by the two-neuron CPG of Table 6.2 on the facing finger pairs with joint-margin feedback "
            "(Eqs. 6.1–6.4)")
    gains = _setting_list([(find(s, "feedback_gain"), "k_s = {}"), (find(s, "velocity_gain"), "k_w = {} rad/s"),
                           (find(s, "lift_gain"), "k_v = {} m/s")])
    if gains:
        text += " (" + ", ".join(gains) + ")"
    grasp = _setting_list([(find(s, "min_normal_force_n"), "at least {} N normal force each"),
                           (find(s, "friction_safety"), "friction cones of μ/{}")])
    text += ("; the grasping fingers pressed with forces balancing the object's weight with soft-finger moments "
             "(Eqs. 6.5–6.7, least total normal force" + (", " + ", ".join(grasp) if grasp else "") + ") at "
             "contact points sensed from each fingertip's force/torque sensor (Appendix B), which also gave "
             "the object centre and the r_i of Eq. 6.8; the first grasp closed until contact was sensed")
    if rotate is not None:
        text += f"; cylinders of {_list(_num(d) for d in rotate)} mm were rotated"
    if lift is not None:
        text += f" and of {_list(_num(d) for d in lift)} mm lifted"
    out = [text + "."]
    timing = _setting_list([(find(s, "timestep_s"), "time step {} s"), (find(s, "duration_s"), "{} s per case"),
                            (find(s, "settle_cycles"), "transient cycles discarded at the start: {}")])
    if timing:
        out.append("Simulation: " + ", ".join(timing) + "; cycle, contact and non-contact periods and the rotation "
                   "(or lift) per cycle were averaged over the remaining cycles of neuron N1.")
    return out


WRITERS = {"validate": validate_text, "grasp": grasp_text, "contact": contact_text, "cpg": cpg_text,
           "fingertip": fingertip_text, "disturbance": disturbance_text, "size_sweep": size_sweep_text}
# Sentences about the data itself (what was recorded), before those about the settings.
FACTS = {"grasp": grasp_facts, "contact": contact_facts}


def methods_sections(derived: Path, params_used: dict, facts: dict, ran: set[str]) -> list[dict]:
    """One section per stage in ``ran``: title, paragraph, and the full settings it was written from."""
    sections = []
    for stage, writer in WRITERS.items():
        if stage not in ran:
            continue
        recorded = read_stage_settings(Path(derived), stage)
        settings = {**params_used.get(stage, {}), **recorded}
        sentences = FACTS.get(stage, lambda f: [])(facts) + writer(settings, facts)
        if not sentences:
            continue
        sections.append({"stage": stage, "title": TITLES[stage], "text": " ".join(sentences),
                         "settings": sorted((k, json.dumps(v, ensure_ascii=False) if not isinstance(v, str) else v)
                                            for k, v in flatten(settings).items() if k)})
    return sections


def as_markdown(sections: list[dict]) -> str:
    if not sections:
        return "# Methods\n\nNo stage has run yet.\n"
    return "# Methods\n\n" + "".join(f"## {s['title']}\n\n{s['text']}\n\n" for s in sections)
