"""``fingergait import xdf``: Lab Streaming Layer recordings (XDF, read with ``pyxdf``), one run each.

Streams go to topics by name or type (``--stream NAME_OR_TYPE=TOPIC``; by default type EMG ->
/emg, Force or FT -> /force, FSR -> /fsr, Markers -> /events), their channels named by the
stream header's ``desc/channels/channel/label`` (``stream:label`` where two streams share a
label) in its ``unit``.  pyxdf synchronises every stream to the recorder's clock (the ClockOffset
chunks) and removes jitter (a linear fit of the stamps); each data stream must then lie on its
nominal rate's grid within half a sample from its first stamp to its last, without breaks
(pyxdf's segments).  Marker streams (nominal rate 0) become events, kind = the marker's text.
Times are seconds from the earliest synchronised stamp of the file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .importers import CsvOptions, ImportedRun, RunLabels, _name_labels, _refuse
from .import_signals import (SourceSignal, add_mapping_arguments, assignments, each_file, mapping_options, sidecar_of,
                             signal_run)
from .rawio import KNOWN_TOPICS

FORMAT = "xdf"
DEFAULT_STREAM_TOPICS = {"emg": "/emg", "force": "/force", "ft": "/force", "fsr": "/fsr", "markers": "/events"}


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


def _on_grid(path: Path, name: str, stamps: np.ndarray, rate: float, info: dict) -> None:
    """A synchronised, dejittered data stream must keep its nominal rate from first to last stamp."""
    if len(info.get("segments", [])) > 1:
        start = info["segments"][1][0]
        raise _refuse(path, f"stream {name!r}", f"a break in the samples at {stamps[start]:.6f} s (pyxdf finds "
                                                f"{len(info['segments'])} segments): expected one continuous recording")
    drift = stamps - stamps[0] - np.arange(stamps.size) / rate
    worst = int(np.argmax(np.abs(drift)))
    if abs(drift[worst]) * rate > 0.5:
        effective = (stamps.size - 1) / (stamps[-1] - stamps[0]) if stamps.size > 1 else float("nan")
        raise _refuse(path, f"stream {name!r}", f"sample {worst} is {drift[worst] * 1e3:.3f} ms off the nominal "
                                                f"{rate:g} Hz grid (effective rate {effective:.6g} Hz): expected "
                                                "samples at the nominal rate")


def read_xdf_streams(path: Path, chosen: dict[str, str]) -> tuple[list[SourceSignal], dict[str, list], list, dict]:
    """(signals, {topic: [labels]}, events, source metadata); ``chosen`` maps stream names or types to topics."""
    import pyxdf

    if not path.is_file():
        raise _refuse(path, "", "no such file: expected an XDF recording")
    with open(path, "rb") as stream:
        magic = stream.read(4)
    if magic != b"XDF:":
        raise _refuse(path, "byte 0", f"starts {magic!r}: expected the XDF magic 'XDF:'")
    try:
        streams, _ = pyxdf.load_xdf(str(path), synchronize_clocks=True, dejitter_timestamps=True, verbose=False)
    except Exception as exc:  # noqa: BLE001 - pyxdf raises struct.error, EOFError, XML errors ... on bad files
        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise _refuse(path, "", f"not a readable XDF file ({type(exc).__name__}: {reason[:160]})") from None
    pending, markers, stamps_seen = [], [], []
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
                rate = float(_first(info, "nominal_srate", "0"))
            except ValueError:
                rate = 0.0
            if not rate > 0:
                raise _refuse(path, f"stream {name!r}", f"nominal_srate {_first(info, 'nominal_srate')!r}: a {topic} "
                                                        "stream needs a positive nominal rate")
            values = np.asarray(stream["time_series"], dtype=float)
            _on_grid(path, name, stamps, rate, info)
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
    metadata = {"source_format": "xdf", "source_files": path.name,
                "source_streams": ",".join(p[0] for p in pending), "source_clock_origin_s": f"{origin:.9f}"}
    return signals, topics, [e for e in events if e[1]], metadata


def xdf_run(path: str | Path, streams: dict[str, str] | None = None, options: CsvOptions = CsvOptions(),
            labels: RunLabels = RunLabels(), sidecar: Path | None = None) -> ImportedRun:
    """One run from an XDF file; ``streams`` maps stream names or types to topics (default by type)."""
    path = Path(path)
    signals, topics, events, metadata = read_xdf_streams(path, streams or {})
    return signal_run(path, signals, topics, options, labels, _name_labels(path), metadata, sidecar, events)


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="Lab Streaming Layer XDF recordings (streams on separate clocks)")
    parser.add_argument("files", nargs="+", type=Path, help=".xdf files, one run each")
    parser.add_argument("--stream", action="append", default=[], metavar="NAME_OR_TYPE=TOPIC",
                        help="stream (by name or type) to a topic: /force, /emg, /fsr or /events (repeatable)")
    add_mapping_arguments(parser, "channel")
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    streams = assignments(args.stream, "--stream", KNOWN_TOPICS)
    options = mapping_options(args)
    return each_file(args, lambda i, path: xdf_run(path, streams, options, labels, sidecar_of(args, i)))
