"""``fingergait import c3d``: motion-capture C3D files (Vicon, Qualisys, Motion Analysis) read with ``ezc3d``.

Analog channels are taken as the file scales them, (stored - ANALOG:OFFSET) x ANALOG:SCALE x
ANALOG:GEN_SCALE (c3d.org user guide), in ANALOG:UNITS, at ANALOG:RATE.  ezc3d applies that
rule on reading but with |OFFSET| (ezc3d src/Channel.cpp, release 1.7), so a negative offset is
corrected here.  By default force platform 1 (FORCE_PLATFORM:CHANNEL) goes to ``/force`` as
Fx..Tz, forces and moments about the platform's origin in its axes (moments in N*mm become
N*m; the TYPE conversions are in ``platform_wrench``), and every other channel in volts goes to
``/emg``; ``--topic/--channel/--unit`` or a sidecar map them otherwise.  The EVENT section
(LABELS, TIMES as minutes and seconds, CONTEXTS) becomes ``/events``.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from .importers import CsvOptions, ImportedRun, RunLabels, _name_labels, _refuse
from .import_signals import (SourceSignal, add_mapping_arguments, each_file, mapping_options, sidecar_of,
                             signal_run, voltage_signals)
from .rawio import FORCE_CHANNELS

FORMAT = "c3d"
# Force platform TYPE -> its analog channels (c3d.org, "FORCE_PLATFORM:TYPE"): 1 Fx Fy Fz Px Py Tz,
# 2 Fx Fy Fz Mx My Mz, 3 Kistler fx12 fx34 fy14 fy23 fz1..fz4, 4 type 2 in volts with CAL_MATRIX.
PLATFORM_CHANNELS = {1: 6, 2: 6, 3: 8, 4: 6}
_LENGTH_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_MOMENT_N_M = {**{spelling: 1.0 for spelling in ("Nm", "N.m", "N*m", "N m", "N·m")},
               **{spelling: 1e-3 for spelling in ("Nmm", "N.mm", "N*mm", "N mm", "N·mm")}}
# ezc3d's child process: time (s) and address space (bytes) it may take for a file of a given size.
READ_SECONDS_MIN = 5.0
READ_BYTES_PER_S = 5e6
READ_MEMORY_BASE = 2 << 30
READ_MEMORY_FACTOR = 16


def _values(parameters: dict, group: str, name: str, default=()):
    entry = parameters.get(group, {}).get(name)
    return default if entry is None else entry["value"]


def _force_platform(path: Path, parameters: dict, signals: list[SourceSignal]) \
        -> tuple[list[SourceSignal], list[SourceSignal], dict[str, str]]:
    """Force platform 1: (its channels, the signals computed from them, {label: Fx..Tz}); empty when the file has none.

    A TYPE 2 platform's channels map as they are; the other types' wrench is computed
    (``platform_wrench``) into six new signals, in N and N*m."""
    used = _values(parameters, "FORCE_PLATFORM", "USED", [0])
    if not len(used) or int(used[0]) < 1:
        return [], [], {}
    kinds = np.asarray(_values(parameters, "FORCE_PLATFORM", "TYPE")).ravel()
    kind = int(kinds[0]) if kinds.size else None
    if kind not in PLATFORM_CHANNELS:
        raise _refuse(path, "FORCE_PLATFORM:TYPE", f"platform 1 is of type {kinds[:1].tolist()}: expected type 1, 2, 3 "
                                                   "or 4 (no conversion to Fx..Tz is defined for it); map its channels "
                                                   "with --channel or a sidecar")
    count = PLATFORM_CHANNELS[kind]
    channels = np.asarray(_values(parameters, "FORCE_PLATFORM", "CHANNEL"))
    # ezc3d gives CHANNEL as (channels, plates) or, for one plate written row-wise, (1, channels)
    first = channels[:, 0] if channels.ndim == 2 and channels.shape[0] >= count else channels.reshape(-1)[:count]
    if first.size != count or not all(1 <= int(c) <= len(signals) for c in first):
        raise _refuse(path, "FORCE_PLATFORM:CHANNEL", f"platform 1 channels {first.tolist()}: expected {count} analog "
                                                      f"channel numbers between 1 and {len(signals)}")
    chosen = [signals[int(c) - 1] for c in first]
    if kind == 2:
        return chosen, [], {s.label: name for s, name in zip(chosen, FORCE_CHANNELS)}
    wrench = platform_wrench(path, kind, parameters, chosen)
    derived = [SourceSignal(f"platform 1 {name}", "N" if i < 3 else "N*m", chosen[0].rate_hz, wrench[i], chosen[0].t0_ns)
               for i, name in enumerate(FORCE_CHANNELS)]
    return chosen, derived, {s.label: name for s, name in zip(derived, FORCE_CHANNELS)}


def _platform_refusal(path: Path, kind: int, problem: str):
    return _refuse(path, "FORCE_PLATFORM", f"platform 1 (type {kind}): {problem}")


def _factor(path: Path, kind: int, unit: str, factors: dict[str, float], what: str) -> float:
    if unit not in factors:
        raise _platform_refusal(path, kind, f"{what} in {unit!r}: expected one of {', '.join(factors)}")
    return factors[unit]


def platform_wrench(path: Path, kind: int, parameters: dict, chosen: list[SourceSignal]) -> np.ndarray:
    """Fx Fy Fz (N) and Tx Ty Tz (N*m) about the platform's origin, in its axes, (6, samples).

    c3d.org's FORCE_PLATFORM:TYPE and ORIGIN pages: type 1 carries the centre of pressure
    (Px, Py) on the working surface and the free moment Tz, the surface ORIGIN(3) away from
    the origin, so M = (Px, Py, ORIGIN(3)) x F + (0, 0, Tz); type 3 (Kistler) carries the
    sensors' forces, a = ORIGIN(1) and b = ORIGIN(2) their half distances, and the moments are
    Kistler's about the sensor plane's centre; type 4 is CAL_MATRIX(:, :, 1) times the volts.
    Lengths of ORIGIN and CAL_MATRIX are in POINT:UNITS."""
    values = np.array([s.values for s in chosen], dtype=float)
    point_units = [str(u).strip() for u in _values(parameters, "POINT", "UNITS", ["mm"])] or ["mm"]
    metre = _factor(path, kind, point_units[0], _LENGTH_M, "POINT:UNITS")
    if kind == 4:
        matrix = np.asarray(_values(parameters, "FORCE_PLATFORM", "CAL_MATRIX", np.zeros(0)), dtype=float)
        if matrix.ndim < 2 or matrix.shape[:2] != (6, 6):
            raise _platform_refusal(path, kind, f"CAL_MATRIX of shape {list(matrix.shape)}: expected 6 x 6 per platform")
        wrench = (matrix.reshape(6, 6, -1)[:, :, 0] @ values) * np.array([1, 1, 1, metre, metre, metre])[:, None]
        return wrench
    force_units = {s.unit for s in (chosen[:3] if kind == 1 else chosen)}
    if force_units != {"N"}:
        raise _platform_refusal(path, kind, f"force channels in {sorted(force_units)}: expected N")
    origin = np.asarray(_values(parameters, "FORCE_PLATFORM", "ORIGIN"), dtype=float).reshape(-1)
    if origin.size < 3:
        raise _platform_refusal(path, kind, f"ORIGIN has {origin.size} values: expected 3")
    if kind == 1:
        fx, fy, fz, px, py, tz = values
        px, py = (p * _factor(path, kind, s.unit, _LENGTH_M, f"{s.label!r}") for p, s in ((px, chosen[3]), (py, chosen[4])))
        tz = tz * _factor(path, kind, chosen[5].unit, _MOMENT_N_M, f"free moment {chosen[5].label!r}")
        surface = origin[2] * metre
        return np.array([fx, fy, fz, py * fz - surface * fy, surface * fx - px * fz, px * fy - py * fx + tz])
    fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = values
    a, b = origin[0] * metre, origin[1] * metre
    return np.array([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4, b * (fz1 + fz2 - fz3 - fz4),
                     a * (-fz1 + fz2 + fz3 - fz4), b * (fx34 - fx12) + a * (fy14 - fy23)])


def _events(parameters: dict) -> list[tuple[int, str, str]]:
    """EVENT:LABELS at EVENT:TIMES on the trial clock (frame 1 at 0 s, as the analog data's t0 is)."""
    used = _values(parameters, "EVENT", "USED", [0])
    count = int(used[0]) if len(used) else 0
    if not count:
        return []
    times = np.asarray(_values(parameters, "EVENT", "TIMES"), dtype=float).reshape(2, -1)
    names = list(_values(parameters, "EVENT", "LABELS"))
    contexts = list(_values(parameters, "EVENT", "CONTEXTS"))
    events = []
    for i in range(min(count, times.shape[1], len(names))):
        seconds = 60.0 * times[0, i] + times[1, i]
        if np.isfinite(seconds) and seconds >= 0 and names[i].strip():
            events.append((int(round(seconds * 1e9)), names[i].strip(), contexts[i].strip() if i < len(contexts) else ""))
    return events


def _ezc3d_contents(path: str) -> dict:
    """What the importer needs of a C3D file, as ezc3d reads it (run in a child process)."""
    import ezc3d

    c3d = ezc3d.c3d(path)
    return {"parameters": {group: {name: {"value": entry["value"]} for name, entry in c3d["parameters"][group].items()
                                   if isinstance(entry, dict) and "value" in entry}
                           for group in ("ANALOG", "FORCE_PLATFORM", "EVENT", "POINT") if group in c3d["parameters"]},
            "analogs": np.asarray(c3d["data"]["analogs"], dtype=float),
            "point_rate": float(c3d["header"]["points"]["frame_rate"]),
            "first_frame": int(c3d["header"]["points"]["first_frame"])}


def _child(connection, path: str, address_space: int) -> None:
    import faulthandler
    import resource

    faulthandler.disable()  # a crash here is reported by the parent, not dumped on the user's terminal
    resource.setrlimit(resource.RLIMIT_AS, (address_space, resource.getrlimit(resource.RLIMIT_AS)[1]))
    try:
        connection.send(("ok", _ezc3d_contents(path)))
    except BaseException as exc:  # noqa: BLE001 - whatever ezc3d raises is the file's problem, reported
        connection.send(("error", (str(exc).splitlines() or [type(exc).__name__])[0]))


def _check_extent(path: Path) -> None:
    """Refuse a file shorter than its header's frames (ezc3d would wait forever for the bytes).

    Header (c3d.org, 16-bit words): 1 parameter block, 2 points, 3 analog values per frame,
    4 and 5 first and last frame, 7-8 the point scale (negative: float data), 9 the data block.
    The parameter block's fourth byte says the processor (84 Intel, 85 DEC, 86 MIPS: big-endian).
    """
    data = path.read_bytes()[:512]
    if len(data) < 512:
        raise _refuse(path, "header", f"{len(data)} bytes: a C3D header is 512")
    parameters_at = (data[0] - 1) * 512
    with open(path, "rb") as stream:
        stream.seek(max(parameters_at, 0))
        parameter_head = stream.read(4)
    if data[0] < 2 or len(parameter_head) < 4 or parameter_head[3] not in (84, 85, 86):
        raise _refuse(path, "header", f"parameter section at block {data[0]}: expected a parameter header "
                                      "with processor type 84, 85 or 86")
    if parameter_head[3] == 85:
        return  # DEC floats: the scale's sign is not where IEEE puts it; ezc3d checks these itself
    order = ">" if parameter_head[3] == 86 else "<"
    points, analogs, first, last = struct.unpack_from(order + "4H", data, 2)
    scale = struct.unpack_from(order + "f", data, 12)[0]
    data_block = struct.unpack_from(order + "H", data, 16)[0]
    frames = last - first + 1 if last >= first else 0
    size = frames * (4 * points + analogs) * (4 if scale < 0 else 2)
    end = (max(data_block, 1) - 1) * 512 + size
    if path.stat().st_size < end:
        raise _refuse(path, "header", f"truncated: the header declares {frames} frames ending at byte {end}, "
                                      f"the file has {path.stat().st_size} bytes")


def read_isolated(path: Path) -> dict:
    """ezc3d's reading in a forked child: on corrupt files ezc3d loops forever (truncations) or
    crashes the process (flipped bytes), so it gets a time limit, a memory limit and its own process."""
    import multiprocessing

    size = path.stat().st_size
    with open("/proc/self/status") as status:  # the child starts with this process's mappings
        mapped = next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:"))
    receiver, sender = multiprocessing.Pipe(duplex=False)
    limit = mapped + int(READ_MEMORY_FACTOR * size + READ_MEMORY_BASE)
    child = multiprocessing.get_context("fork").Process(target=_child, args=(sender, str(path), limit), daemon=True)
    child.start()
    sender.close()
    try:
        if receiver.poll(READ_SECONDS_MIN + size / READ_BYTES_PER_S):
            status, contents = receiver.recv()
        else:
            status, contents = "error", "ezc3d did not finish reading it"
    except EOFError:
        status, contents = "error", "ezc3d crashed reading it"
    finally:
        receiver.close()
        if child.is_alive():
            child.kill()
        child.join()
    if status != "ok":
        raise _refuse(path, "", f"not a readable C3D file ({contents[:160]})")
    return contents


def read_c3d_signals(path: Path) -> tuple[list[SourceSignal], set[str], dict[str, str], list[tuple[int, str, str]],
                                          dict[str, str]]:
    """(signals, force platform 1's labels, its mapping to Fx..Tz, events, source metadata) of one
    C3D file; the signals are the analog channels and those the platform's conversion adds."""
    if not path.is_file():
        raise _refuse(path, "", "no such file: expected a C3D file")
    with open(path, "rb") as stream:
        head = stream.read(2)
    if len(head) < 2 or head[1] != 0x50:  # the header's second byte is the C3D key 0x50
        raise _refuse(path, "byte 1", f"key byte {head[1:2]!r}: expected 0x50, the C3D file key")
    _check_extent(path)
    contents = read_isolated(path)
    try:
        parameters = contents["parameters"]
        analogs = contents["analogs"]
        labels = [str(label).strip() for label in _values(parameters, "ANALOG", "LABELS")]
        units = [str(unit).strip() for unit in _values(parameters, "ANALOG", "UNITS")]
        rate = float(np.asarray(_values(parameters, "ANALOG", "RATE", [0])).ravel()[0])
        offsets = np.asarray(_values(parameters, "ANALOG", "OFFSET"), dtype=float).ravel()
        scales = np.asarray(_values(parameters, "ANALOG", "SCALE"), dtype=float).ravel()
        general = float(np.asarray(_values(parameters, "ANALOG", "GEN_SCALE", [1.0])).ravel()[0])
        point_rate, first_frame = contents["point_rate"], contents["first_frame"]
    except (KeyError, IndexError, TypeError, ValueError) as exc:  # parameters of the wrong shape or type
        raise _refuse(path, "ANALOG", f"parameters not as the C3D format defines them ({type(exc).__name__}: "
                                      f"{str(exc)[:100]})") from None
    if analogs.ndim != 3 or analogs.shape[1] == 0:
        raise _refuse(path, "ANALOG", "no analog channels: expected force and EMG as analog data")
    analogs = analogs[0]
    if len(labels) != analogs.shape[0]:
        raise _refuse(path, "ANALOG:LABELS", f"{len(labels)} labels for {analogs.shape[0]} analog channels")
    if not (np.isfinite(rate) and rate > 0):
        raise _refuse(path, "ANALOG:RATE", f"{rate:g} Hz: expected a positive analog rate")
    if offsets.size >= analogs.shape[0] and scales.size >= analogs.shape[0]:
        negative = offsets[:analogs.shape[0]] < 0
        # ezc3d subtracted |offset|; the file means offset: add back 2|offset| x scale x gen_scale
        analogs[negative] += (2 * -offsets[:analogs.shape[0]][negative] * scales[:analogs.shape[0]][negative]
                              * general)[:, None]
    units = (units + [""] * len(labels))[:len(labels)]
    t0_ns = int(round(first_frame / point_rate * 1e9)) if point_rate > 0 else 0
    signals = [SourceSignal(label, unit, rate, analogs[i], t0_ns) for i, (label, unit) in enumerate(zip(labels, units))]
    metadata = {"source_format": "c3d", "source_files": path.name, "source_signals": ",".join(labels)}
    chosen, derived, plate = _force_platform(path, parameters, signals)
    return signals + derived, {s.label for s in chosen + derived}, plate, _events(parameters), metadata


def c3d_run(path: str | Path, options: CsvOptions = CsvOptions(), labels: RunLabels = RunLabels(),
            sidecar: Path | None = None) -> ImportedRun:
    """One run from a C3D file; labels from options, sidecar or the file name."""
    path = Path(path)
    signals, platform, plate, events, metadata = read_c3d_signals(path)
    default = {"/force": plate, "/emg": voltage_signals(signals, platform)}
    return signal_run(path, signals, default, options, labels, _name_labels(path), metadata, sidecar, events)


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="C3D files (analog force platform and EMG channels), one run each")
    parser.add_argument("files", nargs="+", type=Path, help=".c3d files")
    add_mapping_arguments(parser, "channel")
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    options = mapping_options(args)
    return each_file(args, lambda i, path: c3d_run(path, options, labels, sidecar_of(args, i)))
