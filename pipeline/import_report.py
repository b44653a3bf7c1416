"""What an import made of its files, said in lines a user reads before trusting the run.

One block per run: the run file and its sources, one line per topic (channels with the signal
each came from and its unit, rate, duration and start), the events, one line per signal of the
files left out and why, and the notes the format's reader left (a rate it chose, a unit it took
from a sidecar, a reader's own warning).  ``fingergait import`` prints it after every import,
and ``--dry-run`` prints it without writing anything.
"""
from __future__ import annotations

from .importers import ImportedRun, TopicData


def _channel(name: str, source: str, unit: str, source_unit: str) -> str:
    unit = unit if source_unit in (unit, "") else f"{unit} from {source_unit}"
    return f"{name} [{unit}]" if source == name else f"{name}<-{source} [{unit}]"


def topic_line(topic: TopicData) -> str:
    """``/force: 6 channels at 1000 Hz, 12.5 s from 0 s: Fx<-PF1Fx [N], ...``"""
    sources = topic.sources or topic.channels
    samples = int(topic.grid.slots[-1]) + 1 if topic.grid.slots.size else 0
    gaps = len(topic.grid.segments) - 1
    span = f"{samples / topic.grid.rate_hz:.6g} s from {topic.t0_ns / 1e9:.6g} s"
    if gaps:
        span += f" ({gaps} gap{'s' if gaps > 1 else ''})"
    file_units = topic.source_units or topic.units
    channels = ", ".join(_channel(*names) for names in zip(topic.channels, sources, topic.units, file_units))
    count = len(topic.channels)
    return f"{topic.topic}: {count} channel{'s' if count > 1 else ''} at {topic.grid.rate_hz:.10g} Hz, {span}: {channels}"


def report_lines(run: ImportedRun, target: str) -> list[str]:
    """The report of one run: the run file alone on the first line (scripts read it), then indented lines."""
    # A joined run's inputs are the file joined into it, whose format is the latest joined_format.
    source_format = run.metadata.get("joined_format", run.metadata.get("source_format", "")).split("; ")[-1]
    inputs = ", ".join(p.name for p in run.sources)
    lines = [target, f"  from {inputs}" + (f" ({source_format})" if source_format else "")]
    lines += [f"  {topic_line(topic)}" for topic in run.topics]
    if run.events:
        kinds = sorted({kind for _, kind, _ in run.events})
        shown = ", ".join(kinds[:6]) + (", ..." if len(kinds) > 6 else "")
        lines.append(f"  /events: {len(run.events)} event{'s' if len(run.events) > 1 else ''} ({shown})")
    lines += [f"  left out {signal!r}: {why}" for signal, why in run.left_out]
    lines += [f"  note: {note}" for note in run.notes]
    return lines
