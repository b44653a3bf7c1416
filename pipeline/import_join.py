"""``fingergait import FORMAT FILE --into RUN``: a topic from another file joined to a run on one clock.

Labs record EMG and force with separate devices (an EDF amplifier and a C3D force plate, a CSV
from the grip sensor): each import gives part of a run.  The first is written with
``--partial`` (a run still missing a required topic), and each further file is joined with
``--into RUN``: its topics are placed on RUN's clock by a stated alignment and RUN is rewritten
with all of them (written aside, checked, then renamed over it).  RUN's clock is its file's own
(the times the import report prints).  The alignment is either ``--offset S`` (the file's time
0 is S seconds on RUN's clock) or ``--align-event KIND`` (the
events of that kind in both files, matched in order, must give one offset to within a sample
of the slower topic; else the clocks drift or the events differ, and the join is refused).
A topic RUN already has, topics that do not overlap RUN's in time, or a RUN with gaps are
refused.  Labels and metadata stay RUN's; ``joined_*`` keys record the file, its format and
the alignment.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .importers import Grid, ImportedRun, RunLabels, TopicData, _refuse, _refuse_option, partial_defect
from .layout import parse_run_filename
from .rawio import Recording, read_run


def read_target(target: Path) -> Recording:
    """RUN as the contract reads it; refused on any error but a missing topic (what the join adds)."""
    run, problems = parse_run_filename(target)
    if run is None:
        raise InputError(problems)
    if not target.is_file():
        raise _refuse(target, "", "no such run file: --into expects a run written by an earlier import")
    recording = read_run(target)
    errors = [d for d in recording.defects if d.refuses(strict=False) and not partial_defect(d)]
    if errors:
        raise InputError(errors)
    gapped = [topic for topic, signal in recording.signals.items() if signal.gaps]
    if gapped:
        raise _refuse(target, ", ".join(gapped), "has gaps: a join needs the run's topics without gaps")
    return recording


def target_labels(recording: Recording) -> RunLabels:
    """RUN's labels and metadata, so that the joined file is read as part of RUN."""
    own = {k: v for k, v in recording.metadata.items() if not k.startswith(("source_", "joined_"))}
    return RunLabels(subject=recording.subject, task=recording.task, condition=recording.condition,
                     run=recording.run, metadata=own)


def event_offset(target: Path, recording: Recording, imported: ImportedRun, kind: str) -> float:
    """RUN's time minus the file's time of the ``kind`` events, one offset for all of them."""
    ours = [e.t_s for e in recording.events if e.kind == kind]
    theirs = [t_ns / 1e9 for t_ns, event_kind, _ in imported.events if event_kind == kind]
    source = imported.sources[0]
    if not ours or not theirs:
        missing = target if not ours else source
        raise _refuse(missing, "/events", f"no event {kind!r}: --align-event needs it in both {target.name} and "
                                          f"{source.name} (or give --offset)")
    if len(ours) != len(theirs):
        raise _refuse(source, "/events", f"{len(theirs)} {kind!r} events but {target.name} has {len(ours)}: "
                                         "expected the same events in both files")
    offsets = np.array(ours) - np.array(theirs)
    slowest = min([s.rate_hz for s in recording.signals.values()] + [t.grid.rate_hz for t in imported.topics])
    spread = float(offsets.max() - offsets.min())
    if spread > 1.0 / slowest:
        raise _refuse(source, "/events", f"the {len(ours)} {kind!r} events give offsets {offsets.min():.6f} to "
                                         f"{offsets.max():.6f} s from {target.name}'s: the clocks cannot be aligned by "
                                         f"one offset (a spread of {spread * 1e3:.3f} ms, over one sample at "
                                         f"{slowest:g} Hz)")
    return float(offsets.mean())


def _target_topic(signal) -> TopicData:
    return TopicData(signal.topic, signal.channels, signal.units, 0, Grid(signal.rate_hz, np.arange(signal.n_samples)),
                     signal.data)


def join(target: Path, imported: ImportedRun, offset_s: float | None = None,
         align_event: str | None = None) -> ImportedRun:
    """RUN with ``imported``'s topics and events added on RUN's clock, ready for ``write_runs``."""
    recording = read_target(target)
    if (offset_s is None) == (align_event is None):
        raise _refuse_option("--offset/--align-event", f"give one of them: how {imported.sources[0].name}'s clock "
                                                       f"relates to {target.name}'s")
    shared = sorted(set(recording.signals) & {t.topic for t in imported.topics})
    if shared:
        raise _refuse(imported.sources[0], ", ".join(shared), f"{target.name} has this topic already: a join adds "
                                                               "topics the run lacks")
    added = sorted(k for k, v in imported.metadata.items() if not k.startswith("source_") and recording.metadata.get(k) != v)
    if added:
        raise _refuse(imported.sources[0], "metadata", f"{', '.join(added)} from its sidecar: with --into, the metadata "
                                                       f"is {target.name}'s (import the run again to change it)")
    # RUN's file clock: read_run's times count from its reference topic's first sample, origin_ns.
    shift = recording.origin_ns / 1e9
    if align_event is not None:
        offset_s = event_offset(target, recording, imported, align_event) + shift
        how = f"event {align_event!r} x{sum(e.kind == align_event for e in recording.events)}: {offset_s:+.6f} s"
    else:
        how = f"offset {offset_s:+.6f} s"
    ours = [(s.start_s + shift, s.start_s + shift + s.n_samples / s.rate_hz) for s in recording.signals.values()]
    theirs = [(t.t0_ns / 1e9 + offset_s, t.t0_ns / 1e9 + offset_s + t.data.shape[0] / t.grid.rate_hz)
              for t in imported.topics]
    if max(b for _, b in theirs) <= min(a for a, _ in ours) or min(a for a, _ in theirs) >= max(b for _, b in ours):
        raise _refuse(imported.sources[0], "", f"placed {how} on {target.name}'s clock, its topics "
                                               f"({theirs[0][0]:.3f}-{theirs[0][1]:.3f} s) do not overlap the run's "
                                               f"({min(a for a, _ in ours):.3f}-{max(b for _, b in ours):.3f} s)")
    # RUN's file clock stays, unless the joined topics start before its 0 (file times are >= 0)
    origin = min(0.0, min(a for a, _ in theirs))
    topics = [TopicData(t.topic, t.channels, t.units, int(round((s.start_s + shift - origin) * 1e9)), t.grid, t.data)
              for s, t in ((s, _target_topic(s)) for s in recording.signals.values())]
    topics += [TopicData(t.topic, t.channels, t.units, int(round((t.t0_ns / 1e9 + offset_s - origin) * 1e9)), t.grid,
                         t.data, t.sources, t.source_units) for t in imported.topics]
    # An event of the file that RUN already has (the same kind within a sample of the slower topic,
    # such as the pulses aligned on) is kept once, as RUN's.
    tolerance_s = 1.0 / min([s.rate_hz for s in recording.signals.values()] + [t.grid.rate_hz for t in imported.topics])
    placed = [(t_ns / 1e9 + offset_s, kind, label) for t_ns, kind, label in imported.events]
    new = [(t, kind, label) for t, kind, label in placed
           if not any(e.kind == kind and abs(e.t_s + shift - t) <= tolerance_s for e in recording.events)]
    events = [(int(round((e.t_s + shift - origin) * 1e9)), e.kind, e.label) for e in recording.events]
    events += [(int(round((t - origin) * 1e9)), kind, label) for t, kind, label in new]
    joined = {"joined_" + key.removeprefix("source_"): value for key, value in imported.metadata.items()
              if key.startswith("source_")}
    joined |= {"joined_topics": ",".join(t.topic for t in imported.topics), "joined_alignment": how}
    metadata = dict(recording.metadata)
    for key, value in joined.items():  # a run joined twice keeps both files' entries
        metadata[key] = f"{metadata[key]}; {value}" if key in metadata else value
    note = f"joined {', '.join(t.topic for t in imported.topics)} of {imported.sources[0].name} into {target.name} ({how})"
    if origin < 0:
        note += f"; the run's clock moves by {-origin:+.6f} s so that its earliest sample, the joined file's, is at 0"
    if len(new) < len(placed):
        note += f"; {len(placed) - len(new)} of its events are the run's own, kept once"
    return ImportedRun(list(imported.sources), recording.subject, recording.task, recording.condition,
                       recording.run, metadata, topics, events=sorted(events), left_out=imported.left_out,
                       notes=[*imported.notes, note])
