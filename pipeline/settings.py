"""Every pipeline stage's parameters and the library settings they are made of, with their
constraints declared as data and checked by one validator (as scikit-learn's
``_parameter_constraints``).

A settings class is a frozen dataclass deriving from ``Settings``; it lists its constraints
in ``CONSTRAINTS`` (field name -> ``Interval``, ``Options``, ``Pair`` or ``Each``) and the
ones between fields in ``RELATIONS``.  Constraints are inherited: a stage's parameters derive
from the library settings they configure (``ContactParams`` is a ``BinarizeSettings``,
``GraspParams`` an ``EmgChain`` and a ``ContactRule``), so each knob is declared once and
keeps its params.yaml name down to the function that reads it.  A broken constraint is a
``ValueError`` "<name> must be <constraint> (got <value>)"; ``pipeline.params.from_mapping``
turns it into the one-line InputError that names the params file.

The simulation stages' parameters (sim/) are declared with the same classes beside the
models they configure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Literal

# --------------------------------------------------------------------------- constraints


@dataclass(frozen=True)
class Interval:
    """A number between ``low`` and ``high`` (None: unbounded); ``closed`` says which ends belong."""

    low: float | None = None
    high: float | None = None
    closed: Literal["both", "left", "right", "neither"] = "both"

    def holds(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return False
        if self.low is not None and not (value >= self.low if self.closed in ("both", "left") else value > self.low):
            return False
        if self.high is not None and not (value <= self.high if self.closed in ("both", "right") else value < self.high):
            return False
        return True

    def __str__(self) -> str:
        if self.high is None:
            if self.low is None:
                return "a finite number"
            return f"{'>=' if self.closed in ('both', 'left') else '>'} {self.low:g}"
        if self.low is None:
            return f"{'<=' if self.closed in ('both', 'right') else '<'} {self.high:g}"
        left = "[" if self.closed in ("both", "left") else "("
        right = "]" if self.closed in ("both", "right") else ")"
        return f"in {left}{self.low:g}, {self.high:g}{right}"


POSITIVE = Interval(0, None, "neither")
NON_NEGATIVE = Interval(0, None)
AT_LEAST_ONE = Interval(1, None)
FRACTION = Interval(0, 1, "right")  # (0, 1]


@dataclass(frozen=True)
class Options:
    values: tuple

    def holds(self, value) -> bool:
        return value in self.values

    def __str__(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


@dataclass(frozen=True)
class Pair:
    """(low, high) with both ends ``each`` and low < high."""

    each: Interval = Interval()

    def holds(self, value) -> bool:
        return len(value) == 2 and all(self.each.holds(v) for v in value) and value[0] < value[1]

    def __str__(self) -> str:
        return f"(low, high) with low < high, both {self.each}"


@dataclass(frozen=True)
class Each:
    """Every item of a sequence meets ``item`` (with ``length`` items, when given)."""

    item: Any
    length: int | None = None

    def holds(self, value) -> bool:
        return (self.length is None or len(value) == self.length) and all(self.item.holds(v) for v in value)

    def __str__(self) -> str:
        return (f"{self.length} values" if self.length else "values") + f" each {self.item}"


@dataclass(frozen=True)
class Matches:
    """A value ``test`` accepts, described as ``text``."""

    text: str
    test: Callable[[Any], bool]

    def holds(self, value) -> bool:
        return self.test(value)

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class Relation:
    """A constraint between fields: ``test(*values of names)``, described as ``text``."""

    names: tuple[str, ...]
    text: str
    test: Callable[..., bool]


class Settings:
    """Base of every settings dataclass: ``__post_init__`` runs ``check``."""

    CONSTRAINTS: ClassVar[dict[str, Any]] = {}
    RELATIONS: ClassVar[tuple[Relation, ...]] = ()

    def __post_init__(self):
        check(self)


def check(settings) -> None:
    """Every constraint of ``settings``' class and its bases; the first broken one is a ValueError."""
    constraints: dict[str, Any] = {}
    relations: list[Relation] = []
    for cls in reversed(type(settings).__mro__):
        constraints.update(vars(cls).get("CONSTRAINTS", {}))
        relations += vars(cls).get("RELATIONS", ())
    for name, constraint in constraints.items():
        value = getattr(settings, name)
        optional = isinstance(constraint, tuple)  # (constraint, None): the value may also be None
        if optional and value is None:
            continue
        if not (constraint[0] if optional else constraint).holds(value):
            described = f"{constraint[0]} or null" if optional else str(constraint)
            raise ValueError(f"{name} must be {described} (got {value!r})")
    for relation in relations:
        values = [getattr(settings, name) for name in relation.names]
        if not relation.test(*values):
            got = ", ".join(f"{name}={value!r}" for name, value in zip(relation.names, values))
            raise ValueError(f"need {relation.text} (got {got})")


def optional(constraint) -> tuple:
    """``constraint``, or None."""
    return (constraint, None)


# --------------------------------------------------------------------------- library settings


@dataclass(frozen=True)
class BinarizeSettings(Settings):
    """The two-level touch/release rule of ``pipeline.binarize``."""

    # Threshold at this fraction of the touch-release span above the release level ...
    level_fraction: float = 0.1
    # ... with a hysteresis band of +/- this fraction of the span.
    hysteresis: float = 0.05
    # Sliding window for the release and touch levels (follows slow drift).
    level_window_s: float = 6.0
    # Shorter touches are dropped; shorter releases inside a touch are bridged (contact bounce).
    min_touch_s: float = 0.08
    min_release_s: float = 0.08
    # A channel is usable when its touch-release span is this many times its sample noise.
    min_contrast: float = 5.0

    CONSTRAINTS = {"level_window_s": POSITIVE, "min_contrast": POSITIVE, "min_touch_s": NON_NEGATIVE,
                   "min_release_s": NON_NEGATIVE}
    RELATIONS = (Relation(("level_fraction", "hysteresis"), "0 <= hysteresis < level_fraction < 1 - hysteresis",
                          lambda fraction, band: 0.0 <= band < fraction < 1.0 - band),)


@dataclass(frozen=True)
class ContactRule(Settings):
    """Grip-force contact episodes of ``pipeline.force``: two thresholds and three durations."""

    # Grip force above contact_threshold_n (above baseline) starts a grasp, the trailing edge
    # below release_threshold_n ends it; shorter breaks merge, shorter contacts are dropped.
    contact_threshold_n: float = 0.2
    release_threshold_n: float = 0.1
    min_contact_s: float = 0.2
    min_release_s: float = 0.3
    # Stretches above the thresholds shorter than this are glitches (a touch bounce lasts longer).
    min_touch_s: float = 0.01

    CONSTRAINTS = {"release_threshold_n": POSITIVE, "min_contact_s": NON_NEGATIVE, "min_release_s": NON_NEGATIVE,
                   "min_touch_s": NON_NEGATIVE}
    RELATIONS = (Relation(("release_threshold_n", "contact_threshold_n"), "release_threshold_n <= contact_threshold_n",
                          lambda off, on: off <= on),)


EMG_CHAINS = ("thesis", "seniam")


@dataclass(frozen=True)
class EmgChain(Settings):
    """One EMG processing chain of ``pipeline.emg`` with its settings."""

    # "thesis" (zero-phase Butterworth low-pass, then full-wave rectification, Ch. 3.3.3)
    # or "seniam" (band-pass, rectification, low-pass envelope).
    emg_chain: Literal["thesis", "seniam"] = "thesis"
    # Butterworth design order; each filter runs forward and backward, doubling the effective order.
    filter_order: int = 4
    thesis_lowpass_hz: float = 30.0
    seniam_band_hz: tuple[float, float] = (20.0, 450.0)
    seniam_envelope_hz: float = 6.0
    # Subtract each finite stretch's mean before filtering (the amplifier's DC offset).
    remove_dc: bool = True

    CONSTRAINTS = {"emg_chain": Options(EMG_CHAINS), "filter_order": AT_LEAST_ONE,
                   "thesis_lowpass_hz": POSITIVE, "seniam_band_hz": Pair(POSITIVE), "seniam_envelope_hz": POSITIVE}

    def cutoffs_hz(self) -> list[float]:
        if self.emg_chain == "thesis":
            return [self.thesis_lowpass_hz]
        return [*self.seniam_band_hz, self.seniam_envelope_hz]

    def describe(self) -> dict:
        """The settings as ISEK asks a paper to report them (type, order, cut-offs, direction)."""
        steps = ["DC offset removal (segment mean)"] if self.remove_dc else []
        if self.emg_chain == "thesis":
            steps += [f"Butterworth low-pass {self.thesis_lowpass_hz:g} Hz", "full-wave rectification"]
        else:
            low, high = self.seniam_band_hz
            steps += [f"Butterworth band-pass {low:g}-{high:g} Hz", "full-wave rectification",
                      f"Butterworth low-pass envelope {self.seniam_envelope_hz:g} Hz"]
        return {
            "chain": self.emg_chain,
            "steps": steps,
            "filter": "Butterworth, second-order sections, applied forward and backward (scipy.signal.sosfiltfilt, zero phase)",
            "design_order": self.filter_order,
            "effective_order": 2 * self.filter_order,
            "cutoffs_hz": self.cutoffs_hz(),
            "remove_dc": self.remove_dc,
        }


# --------------------------------------------------------------------------- the pipeline stages


@dataclass(frozen=True)
class ValidateParams(Settings):
    # strict: refuse the whole run on any data defect instead of excluding what it touches.
    # (The reference channel every rotate run must have is ContactParams.reference_channel.)
    strict: bool = False


THESIS_RULES = ("thumb>ring", "ring>index", "index>thumb")


def _is_rule(rule: str) -> bool:
    parts = rule.split(">")
    return len(parts) == 2 and all(parts) and parts[0] != parts[1]


@dataclass(frozen=True)
class ContactParams(BinarizeSettings):
    # Topic holding one contact channel per finger (or foot sensor, or simulated fingertip).
    topic: str = "/fsr"
    # Channel whose touch onsets cut the cycles (thesis: the thumb); validate checks every
    # rotate run has it, cpg puts its finger first.
    reference_channel: str = "thumb"
    # Channels to analyse; empty = every channel of the topic.
    channels: tuple[str, ...] = ()
    # Accepted cycle durations, inclusive (thesis: 0.7-0.8 s).
    min_cycle_s: float = 0.7
    max_cycle_s: float = 0.8
    # Kept cycles are resampled to this period before averaging (thesis: 0.8 s).
    target_period_s: float = 0.8
    # "a>b": when finger a touches, finger b releases (thesis Ch. 4.2.3).
    rules: tuple[str, ...] = THESIS_RULES
    # Largest |release - touch| phase difference for a rule to hold, as a fraction of the cycle.
    rule_tolerance: float = 0.05
    # Seconds of signal shown in each run's raster figure (thesis Fig. 4.3 shows 2 s).
    raster_window_s: float = 4.0
    figures: bool = True

    CONSTRAINTS = {"reference_channel": Matches("a channel name", bool), "min_cycle_s": POSITIVE,
                   "target_period_s": POSITIVE, "raster_window_s": POSITIVE,
                   "rule_tolerance": Interval(0, 0.5, "left"),
                   "rules": Each(Matches("'touching_finger>releasing_finger', e.g. 'thumb>ring'", _is_rule))}
    RELATIONS = (Relation(("min_cycle_s", "max_cycle_s"), "min_cycle_s < max_cycle_s", lambda low, high: low < high),)


@dataclass(frozen=True)
class GraspParams(ContactRule, EmgChain):
    # Pre-contact window [onset - precontact_window_s, onset) (the thesis' 0.4 s pre-contact period).
    precontact_window_s: float = 0.4
    # Saturation: |raw EMG| at or above this level (EMG unit); null = detect clipping, i.e.
    # saturation_min_samples consecutive samples stuck at the channel's extreme value.
    saturation_level: float | None = None
    saturation_min_samples: int = 3
    # Hold phase: load force at or above this fraction of its plateau.
    hold_load_fraction: float = 0.9
    # Friction coefficient mu for the safety margin mu*f_g/f_l (Eq. 3.2); null = not computed.
    friction_coefficient: float | None = None
    # Adjustment the significance column uses (p_bonferroni and p_holm are both written).
    adjust: Literal["bonferroni", "holm"] = "bonferroni"
    # Muscle of the time-locked, bar and Table 3.2 figures (the thesis' AbPB).
    figure_muscle: str = "AbPB"
    # Span of the time-locked averages around contact onset, s.
    timelock_s: tuple[float, float] = (-1.0, 1.5)

    CONSTRAINTS = {"precontact_window_s": POSITIVE, "saturation_level": optional(POSITIVE),
                   "saturation_min_samples": Interval(2, None), "hold_load_fraction": FRACTION,
                   "friction_coefficient": optional(POSITIVE), "adjust": Options(("bonferroni", "holm")),
                   "timelock_s": Matches("(before, after) with before < 0 < after",
                                         lambda span: len(span) == 2 and span[0] < 0 < span[1])}


@dataclass(frozen=True)
class ReportParams(Settings):
    title: str = "fingergait report"
    # Figures wider than this are downscaled before embedding (keeps pages a few MB at most).
    figure_max_width_px: int = 1200
    # Per section and page; the rest are listed by name (subject pages show each subject's own;
    # the disturbance and size-sweep sections, whose figures do not grow with the study, show all).
    max_figures_per_section: int = 8
    # Longer tables are cut, saying how many rows were left out (the CSV under derived/ has them all).
    max_table_rows: int = 400

    CONSTRAINTS = {"figure_max_width_px": AT_LEAST_ONE, "max_figures_per_section": AT_LEAST_ONE,
                   "max_table_rows": AT_LEAST_ONE}
