"""``fingergait import xdf``: Lab Streaming Layer recordings (XDF, read with ``pyxdf``), one run each.

Streams go to topics by name or type (``--stream NAME_OR_TYPE=TOPIC``; by default type EMG ->
/emg, Force or FT -> /force, FSR -> /fsr, Markers -> /events), their channels named by the
stream header's ``desc/channels/channel/label`` (``stream:label`` where two streams share a
label) in its ``unit``.  pyxdf synchronises every stream to the recorder's clock (the ClockOffset
chunks) and removes jitter (a linear fit of the stamps per segment).  A data stream (numbers, not
strings) must then be one segment (a pause or a clock reset is refused) on one rate's grid within
half a sample from its first stamp to its last.  ``--rate`` chooses the rate: ``nominal`` (the
header's nominal_srate), ``effective`` (pyxdf's fitted effective_srate: real devices run slightly
off their nominal rate, 128.072 Hz for 128) or ``auto`` (the default: nominal when the samples keep
it, else effective if within ``AUTO_DEVIATION`` of nominal, else refused).  The choice is written
in the run's ``source_rates`` metadata and said in the import report.  A dropout shorter than
pyxdf's break (1 s and 500 samples) is spread by its fit: the effective rate then reads low.  What
pyxdf logs, prints or warns while reading stays off the terminal: each distinct message becomes a
note of the report.  Marker streams (nominal rate 0)
become events, kind = the marker's text.  Times are seconds from the earliest synchronised stamp
of the file.
"""
from __future__ import annotations

import io
import logging
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

from .importers import CsvOptions, ImportedRun, RunLabels, _name_labels, _refuse
from .import_signals import (SourceSignal, add_mapping_arguments, assignments, each_file, mapping_options, sidecar_of,
                             signal_run)
from .rawio import KNOWN_TOPICS, valid_rate

FORMAT = "xdf"
DEFAULT_STREAM_TOPICS = {"emg": "/emg", "force": "/force", "ft": "/force", "fsr": "/fsr", "markers": "/events"}
RATES = ("auto", "nominal", "effective")
# --rate auto takes the effective rate only this close to the nominal one.  The real devices of
# issue 31 ran 0.06 % (128.072 Hz for 128), 0.08 % (250.204 for 250) and 2.2 % (50.84 for 52)
# off; clock_resets.xdf's BioSemi, 6.8 % off (93.24 Hz for 100), has lost samples in its fit.
AUTO_DEVIATION = 0.05


def _first(info: dict, key: str, default: str = "") -> str:
    value = info.get(key, [default])
    return str(value[0]) if isinstance(value, list) and value else str(value or default)


def _channel_descriptions(info: dict, count: int) -> list[tuple[str, str]]:
    """(label, unit) of each channel from the header's desc, else ch1.. in a.u."""
    try:
        channels = info["desc"][0]["channels"][0]["channel"]
        described = [(_first(c, "label").strip(), _first(c, "unit", "a.u.").strip() or "a.u.") for c in channels]
    except (KeyError, IndexError, TypeError):
        described = []
    if len(described) != count or not all(label for label, _ in described):
        return [(f"ch{i + 1}", "a.u.") for i in range(count)]
    return described


class _Messages(logging.Handler):
    """The text of every record logged to it, one line each."""

    def __init__(self):
        super().__init__()
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def _load_quietly(path: Path) -> tuple[list[dict], list[str]]:
    """pyxdf's streams of ``path`` and the distinct messages it logged, printed or warned while reading them.

    pyxdf logs warnings (a clock segment it cannot use, a corrupt chunk) and tracebacks through
    the "pyxdf" logger, which would reach the terminal through the root logger's handlers or
    logging's last resort; here they reach neither, and the caller turns them into notes.
    """
    import pyxdf

    logger = logging.getLogger("pyxdf")
    collected, printed = _Messages(), io.StringIO()
    propagate = logger.propagate
    logger.addHandler(collected)
    logger.propagate = False
    try:
        with warnings.catch_warnings(record=True) as warned, redirect_stdout(printed), redirect_stderr(printed):
            warnings.simplefilter("always")
            streams, _ = pyxdf.load_xdf(str(path), synchronize_clocks=True, dejitter_timestamps=True, verbose=False)
    finally:
        logger.removeHandler(collected)
        logger.propagate = propagate
    said = collected.lines + [str(w.message) for w in warned] + printed.getvalue().splitlines()
    return streams, list(dict.fromkeys(" ".join(line.split()) for line in said if line.strip()))


def _off_grid(stamps: np.ndarray, rate: float) -> tuple[int, float] | None:
    """The sample farthest from ``rate``'s grid through the first stamp and its offset in s, if over half a sample."""
    drift = stamps - stamps[0] - np.arange(stamps.size) / rate
    worst = int(np.argmax(np.abs(drift)))
    return (worst, float(drift[worst])) if abs(drift[worst]) * rate > 0.5 else None


def _one_segment(path: Path, name: str, stamps: np.ndarray, segments: list[tuple[int, int]]) -> None:
    """A data stream pyxdf splits into segments is refused under every --rate.

    A segment ends where the stamps pause (over 1 s and 500 samples) or the device's clock resets
    (clock_resets.xdf: the sender's stamps jump from 653288 s back to 100 s).  pyxdf fits each
    segment its own rate (there 93.24 Hz, then 92.67 Hz), so no one grid holds both parts, and the
    gap's length rests on the clock offsets measured across the break, the least certain times of
    the file.  Importing it as one run with a gap would write samples at times no clock measured;
    a user expects to be told, and to import the parts as separate recordings.
    """
    if len(segments) < 2:
        return
    (start, stop), (after, end) = segments[0], segments[1]

    def rate(first: int, last: int) -> str:
        span = stamps[last] - stamps[first]
        return f"{(last - first) / span:.6g} Hz" if last > first and span > 0 else f"{last - first + 1} stamps at one time"

    raise _refuse(path, f"stream {name!r}", f"a break in the samples after sample {stop} (pyxdf finds "
                                            f"{len(segments)} segments: {stop - start + 1} samples at "
                                            f"{rate(start, stop)}, then a {stamps[after] - stamps[stop]:.6g} s gap "
                                            f"and {end - after + 1} samples at {rate(after, end)}): expected one "
                                            "continuous recording")


def _stream_rate(path: Path, name: str, stamps: np.ndarray, nominal: float, info: dict,
                 choice: str) -> tuple[float, str, str]:
    """(rate, ``source_rates`` text, report note) of a synchronised, dejittered data stream under ``--rate choice``."""
    _one_segment(path, name, stamps, info.get("segments", []))
    effective = float(info.get("effective_srate") or 0.0)
    off_nominal = _off_grid(stamps, nominal)
    if choice == "nominal" or choice == "auto" and off_nominal is None:
        if off_nominal is not None:
            worst, offset = off_nominal
            raise _refuse(path, f"stream {name!r}", f"sample {worst} is {offset * 1e3:.3f} ms off the nominal "
                                                    f"{nominal:g} Hz grid (effective rate {effective:.6g} Hz): "
                                                    "expected samples at the nominal rate (--rate effective writes "
                                                    "the stream at its measured rate)")
        return (nominal, f"{name}: nominal {nominal:.10g} Hz",
                f"stream {name!r} at its nominal rate {nominal:.10g} Hz (pyxdf's effective rate {effective:.10g} Hz)")
    if not valid_rate(effective):
        raise _refuse(path, f"stream {name!r}", f"{stamps.size} sample{'s' if stamps.size != 1 else ''}, effective "
                                                f"rate {effective!r}: expected stamps pyxdf can fit a rate to")
    off_effective = _off_grid(stamps, effective)
    if off_effective is not None:
        worst, offset = off_effective
        raise _refuse(path, f"stream {name!r}", f"sample {worst} is {offset * 1e3:.3f} ms off the grid of its "
                                                f"effective rate {effective:.10g} Hz (nominal {nominal:g} Hz): "
                                                "expected samples at one rate")
    deviation = abs(effective / nominal - 1)
    if choice == "auto" and deviation > AUTO_DEVIATION:
        raise _refuse(path, f"stream {name!r}", f"effective rate {effective:.6g} Hz is {deviation:.1%} off the nominal "
                                                f"{nominal:g} Hz: expected a clock's drift (within "
                                                f"{AUTO_DEVIATION:.0%}; lost samples spread by the fit read so too): "
                                                "--rate effective writes the stream at its measured rate")
    why = f": sample {off_nominal[0]} is {off_nominal[1] * 1e3:.3f} ms off its grid" if off_nominal else ""
    return (effective, f"{name}: effective {effective!r} Hz (nominal {nominal:.10g})",
            f"stream {name!r} at its effective rate {effective:.10g} Hz, pyxdf's fit of its stamps "
            f"(nominal {nominal:.10g} Hz{why})")


def read_xdf_streams(path: Path, chosen: dict[str, str], rate_choice: str = "auto") \
        -> tuple[list[SourceSignal], dict[str, list], list, dict, list[str]]:
    """(signals, {topic: [labels]}, events, source metadata, report notes).

    ``chosen`` maps stream names or types to topics; ``rate_choice`` is --rate.
    """
    if not path.is_file():
        raise _refuse(path, "", "no such file: expected an XDF recording")
    with open(path, "rb") as stream:
        magic = stream.read(4)
    if magic != b"XDF:":
        raise _refuse(path, "byte 0", f"starts {magic!r}: expected the XDF magic 'XDF:'")
    try:
        streams, said = _load_quietly(path)
    except Exception as exc:  # noqa: BLE001 - pyxdf raises struct.error, EOFError, XML errors ... on bad files
        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise _refuse(path, "", f"not a readable XDF file ({type(exc).__name__}: {reason[:160]})") from None
    pending, markers, stamps_seen, rates, notes = [], [], [], [], []
    for stream in streams:
        info = stream["info"]
        name, kind = _first(info, "name"), _first(info, "type")
        topic = chosen.get(name, chosen.get(kind, DEFAULT_STREAM_TOPICS.get(kind.lower())))
        stamps = np.asarray(stream["time_stamps"], dtype=float)
        if topic is None or not stamps.size:
            continue
        if topic == "/events":
            markers.append((stamps, stream["time_series"]))
        else:
            try:
                nominal = float(_first(info, "nominal_srate", "0"))
            except ValueError:
                nominal = 0.0
            if not nominal > 0:
                raise _refuse(path, f"stream {name!r}", f"nominal_srate {_first(info, 'nominal_srate')!r}: a {topic} "
                                                        "stream needs a positive nominal rate")
            if _first(info, "channel_format") == "string":
                raise _refuse(path, f"stream {name!r}", f"channel_format 'string': a {topic} stream needs numbers "
                                                        "(map a text stream to /events)")
            values = np.asarray(stream["time_series"], dtype=float)
            rate, source_rate, note = _stream_rate(path, name, stamps, nominal, info, rate_choice)
            rates.append(source_rate)
            notes.append(note)
            pending.append((name, topic, rate, stamps, values.reshape(stamps.size, -1), info))
        stamps_seen.append(stamps[0])
    if not pending:
        raise _refuse(path, "", "no stream maps to /force, /emg or /fsr: give --stream NAME_OR_TYPE=TOPIC "
                                f"(streams: {[_first(s['info'], 'name') + ' (' + _first(s['info'], 'type') + ')' for s in streams]})")
    origin = min(stamps_seen)
    described = [(p, _channel_descriptions(p[5], p[4].shape[1])) for p in pending]
    counts: dict[str, int] = {}
    for _, channels in described:
        for label, _ in channels:
            counts[label] = counts.get(label, 0) + 1
    signals, topics = [], {}
    for (name, topic, rate, stamps, values, _), channels in described:
        t0_ns = int(round((stamps[0] - origin) * 1e9))
        for i, (label, unit) in enumerate(channels):
            label = label if counts[label] == 1 else f"{name}:{label}"
            signals.append(SourceSignal(label, unit, rate, values[:, i], t0_ns))
            topics.setdefault(topic, []).append(label)
    events = [(int(round((t - origin) * 1e9)), str(sample[0] if isinstance(sample, list) else sample).strip(), "")
              for stamps, series in markers for t, sample in zip(stamps, series)]
    metadata = {"source_format": "xdf", "source_files": path.name, "source_streams": ",".join(p[0] for p in pending),
                "source_rates": "; ".join(rates), "source_clock_origin_s": f"{origin:.9f}"}
    return signals, topics, [e for e in events if e[1]], metadata, notes + [f"pyxdf: {line}" for line in said]


def xdf_run(path: str | Path, streams: dict[str, str] | None = None, options: CsvOptions = CsvOptions(),
            labels: RunLabels = RunLabels(), sidecar: Path | None = None, rate: str = "auto") -> ImportedRun:
    """One run from an XDF file; ``streams`` maps stream names or types to topics (default by type); ``rate``: --rate."""
    path = Path(path)
    signals, topics, events, metadata, notes = read_xdf_streams(path, streams or {}, rate)
    return signal_run(path, signals, topics, options, labels, _name_labels(path), metadata, sidecar, events,
                      notes=notes)


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="Lab Streaming Layer XDF recordings (streams on separate clocks)")
    parser.add_argument("files", nargs="+", type=Path, help=".xdf files, one run each")
    parser.add_argument("--stream", action="append", default=[], metavar="NAME_OR_TYPE=TOPIC",
                        help="stream (by name or type) to a topic: /force, /emg, /fsr or /events (repeatable)")
    parser.add_argument("--rate", choices=RATES, default="auto",
                        help="rate of each data stream: its header's nominal rate, pyxdf's fitted effective rate, "
                             "or auto (default): nominal when the samples keep it, else effective")
    add_mapping_arguments(parser, "channel")
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    streams = assignments(args.stream, "--stream", KNOWN_TOPICS)
    options = mapping_options(args)
    return each_file(args, lambda i, path: xdf_run(path, streams, options, labels, sidecar_of(args, i), args.rate))
