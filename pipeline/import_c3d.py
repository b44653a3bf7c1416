"""``fingergait import c3d``: motion-capture C3D files (Vicon, Qualisys, Motion Analysis) read with ``ezc3d``.

Analog channels are taken as the standard scales them, (stored - ANALOG:OFFSET) x ANALOG:SCALE x
ANALOG:GEN_SCALE (c3d.org user guide), in ANALOG:UNITS, at ANALOG:RATE; with ANALOG:FORMAT
UNSIGNED the words and OFFSET are unsigned.  ezc3d reads signed words less |OFFSET|
(src/Channel.cpp), so ``offset_correction`` adds the difference.  LABELS and UNITS padded beyond
ANALOG:USED are cut, empty labels named by position, writers' unit spellings (``nt``,
``Newtons``, a four-character ``mete``) read as the units they mean, and each such reading is a
note of the import report.  By default force platform 1 (``--platform N`` another) goes to
``/force`` as Fx..Tz, forces and moments about the platform's origin in its own axes (the TYPE
conversions are in ``platform_wrench``); its channels must be in N and N*m (a TYPE 2 platform in
volts is refused until ``--calibration`` gives its sensitivities).  The other channels in volts go to
``/emg``, but the other platforms' channels and those whose label names a switch, trigger or
sensor; every channel left out is listed with the reason.  ``--topic/--channel/--unit`` or a
sidecar map them otherwise.  The EVENT section (LABELS, TIMES as minutes and seconds, 2-D or
flat, CONTEXTS) becomes ``/events``.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .importers import UNIT_CONVERSIONS, CsvOptions, ImportedRun, RunLabels, _name_labels, _refuse
from .import_signals import (VOLTAGE_UNITS, SourceSignal, add_mapping_arguments, each_file, mapping_options,
                             sidecar_of, signal_run)
from .rawio import FORCE_CHANNELS

FORMAT = "c3d"
# Force platform TYPE -> its analog channels (c3d.org, "FORCE_PLATFORM:TYPE"): 1 Fx Fy Fz Px Py Tz,
# 2 Fx Fy Fz Mx My Mz, 3 Kistler fx12 fx34 fy14 fy23 fz1..fz4, 4 type 2 in volts with CAL_MATRIX.
PLATFORM_CHANNELS = {1: 6, 2: 6, 3: 8, 4: 6}
_LENGTH_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
# Unit strings C3D writers use for the contract's units: fixed-width fields cut "meters" to "mete";
# c3d.org's 1990s samples write newtons as "nt"; spelled-out names (Kistler's "Newtons", "Volts").
C3D_UNIT_SPELLINGS = {**{spelling: "m" for spelling in ("mete", "meter", "metre", "meters", "metres")},
                      **{spelling: "N" for spelling in ("nt", "Newton", "Newtons", "newton", "newtons")},
                      "ntmm": "Nmm", "ntm": "Nm", "N-M": "Nm", "N-mm": "Nmm",
                      **{spelling: "V" for spelling in ("Volt", "Volts", "volt", "volts")},
                      **{spelling: "mV" for spelling in ("millivolt", "millivolts")}}
INTEGER_WORDS = 1 << 16
_MOMENT_N_M = {"N*m": 1.0, **{spelling: factor for spelling, (unit, factor) in UNIT_CONVERSIONS["/force"].items()
                                if unit == "N*m"}}
# ezc3d's child process: time (s) and address space (bytes) it may take for a file of a given size.
READ_SECONDS_MIN = 5.0
READ_BYTES_PER_S = 5e6
READ_MEMORY_BASE = 2 << 30
READ_MEMORY_FACTOR = 16


def _values(parameters: dict, group: str, name: str, default=()):
    entry = parameters.get(group, {}).get(name)
    return default if entry is None else entry["value"]


@dataclass(frozen=True)
class Platforms:
    """The file's force platforms as the importer uses them: which one becomes /force and how."""

    chosen: list[SourceSignal]  # the chosen platform's analog channels
    derived: list[SourceSignal]  # Fx..Tz computed from them (types 1, 3, 4), else empty
    mapping: dict[str, str]  # signal label -> Fx..Tz
    reasons: dict[str, str]  # label -> why it is not imported by default (the other platforms' channels)
    notes: list[str]  # platforms the file describes wrongly, ignored


def platform_channels(parameters: dict) -> list[list[int]]:
    """FORCE_PLATFORM:CHANNEL as one list of analog channel numbers (1-based) per platform.

    ezc3d gives CHANNEL as (rows, platforms), or (1, channels) for one platform written row-wise.
    Writers pad the rows beyond a platform's channel count with zeros (MotionMonitor: 8 rows
    for a type 4 platform's 6): zero means no channel and is dropped."""
    used = _values(parameters, "FORCE_PLATFORM", "USED", [0])
    plates = int(used[0]) if len(used) else 0
    channels = np.asarray(_values(parameters, "FORCE_PLATFORM", "CHANNEL", np.zeros(0)))
    if channels.ndim == 2 and channels.shape[0] == 1 and plates == 1:
        channels = channels.T
    if channels.ndim == 1:
        channels = channels[:, None]
    return [[int(c) for c in channels[:, plate] if int(c) != 0] for plate in range(min(plates, channels.shape[1]))]


def _force_platform(path: Path, parameters: dict, signals: list[SourceSignal], number: int = 1) -> Platforms:
    """Platform ``number``'s wrench for /force; the other platforms' channels left out, each saying how to choose it.

    A TYPE 2 platform's channels map as they are (their units checked where they become
    /force); the other types' wrench is computed (``platform_wrench``) into six new signals,
    in N and N*m."""
    columns = platform_channels(parameters)
    if not columns:
        if number != 1:
            raise _refuse(path, "FORCE_PLATFORM", f"no force platform: --platform {number} cannot be imported")
        return Platforms([], [], {}, {}, [])
    if not 1 <= number <= len(columns):
        raise _refuse(path, "FORCE_PLATFORM", f"--platform {number}: the file has platforms 1 to {len(columns)}")
    exist = [all(1 <= c <= len(signals) for c in numbers) for numbers in columns]
    if not exist[number - 1]:
        raise _refuse(path, "FORCE_PLATFORM:CHANNEL", f"platform {number} channels {columns[number - 1]}: expected analog "
                                                      f"channel numbers between 1 and {len(signals)}")
    notes = [f"FORCE_PLATFORM:CHANNEL gives platform {plate} the channels {numbers}, but the file has "
             f"{len(signals)}: platform {plate} is ignored"
             for plate, (numbers, ok) in enumerate(zip(columns, exist), start=1) if not ok]
    reasons = {signals[c - 1].label: f"force platform {plate} (give --platform {plate} to import it as /force)"
               for plate, (numbers, ok) in enumerate(zip(columns, exist), start=1) if plate != number and ok
               for c in numbers}
    kinds = np.asarray(_values(parameters, "FORCE_PLATFORM", "TYPE")).ravel()
    kind = int(kinds[number - 1]) if kinds.size >= number else None
    if kind not in PLATFORM_CHANNELS:
        raise _refuse(path, "FORCE_PLATFORM:TYPE", f"platform {number} is of type {kinds[number - 1:number].tolist()}: "
                                                   "expected type 1, 2, 3 or 4 (no conversion to Fx..Tz is defined "
                                                   "for it); map its channels with --channel or a sidecar")
    count = PLATFORM_CHANNELS[kind]
    first = columns[number - 1]
    if len(first) != count:
        raise _refuse(path, "FORCE_PLATFORM:CHANNEL", f"platform {number} channels {first}: expected {count} analog "
                                                      f"channel numbers for a type {kind} platform")
    chosen = [signals[c - 1] for c in first]
    if kind == 2:
        return Platforms(chosen, [], {s.label: name for s, name in zip(chosen, FORCE_CHANNELS)}, reasons, notes)
    wrench, names, conversion_notes = platform_wrench(path, kind, parameters, chosen, number)
    derived = [SourceSignal(f"platform {number} {name}", "N" if i < 3 else "N*m", chosen[0].rate_hz, wrench[i],
                            chosen[0].t0_ns) for i, name in enumerate(names)]
    reasons.update({s.label: f"force platform {number}'s type {kind} channel, converted into Fx..Tz" for s in chosen})
    return Platforms(chosen, derived, {s.label: name for s, name in zip(derived, names)}, reasons,
                     notes + conversion_notes)


def _platform_refusal(path: Path, number: int, kind: int, problem: str):
    return _refuse(path, "FORCE_PLATFORM", f"platform {number} (type {kind}): {problem}")


def _factor(path: Path, number: int, kind: int, unit: str, factors: dict[str, float], what: str) -> float:
    if unit not in factors:
        raise _platform_refusal(path, number, kind, f"{what} in {unit!r}: expected one of {', '.join(factors)}")
    return factors[unit]


def _platform_column(values: np.ndarray, rows: int, number: int) -> np.ndarray:
    """Platform ``number``'s column of a (rows, platforms) parameter such as ORIGIN; a flat one is column-major."""
    if values.ndim >= 2 and values.shape[0] == rows:
        return values.reshape(rows, -1)[:, number - 1] if values.reshape(rows, -1).shape[1] >= number else np.zeros(0)
    flat = values.reshape(-1)
    return flat[(number - 1) * rows:number * rows]


# Type 4 channels: CAL_MATRIX maps volts (c3d.org); a channel given in mV or uV is scaled to V first.
_TYPE_4_VOLTS = {"V": 1.0, "mV": 1e-3, "uV": 1e-6, "": 1.0}


def platform_wrench(path: Path, kind: int, parameters: dict, chosen: list[SourceSignal],
                    number: int = 1) -> tuple[np.ndarray, tuple[str, ...], list[str]]:
    """(wrench rows, their Fx..Tz names, notes): forces (N) and moments (N*m) about the platform's
    origin, in its axes.

    c3d.org's FORCE_PLATFORM:TYPE and ORIGIN pages: type 1 carries the centre of pressure
    (Px, Py) on the working surface and the free moment Tz, the surface ORIGIN(3) away from
    the origin, so M = (Px, Py, ORIGIN(3)) x F + (0, 0, Tz); type 3 (Kistler) carries the
    sensors' forces, a = ORIGIN(1) and b = ORIGIN(2) their half distances, and the moments are
    Kistler's about the sensor plane's centre (without a and b they are unknown: left out);
    type 4 is CAL_MATRIX(:, :, n) times the volts.  Lengths of ORIGIN and CAL_MATRIX are in
    POINT:UNITS.  Types 1 and 3 need their channels in N: --calibration applies to Fx..Tz,
    after this conversion, so a type 1 or 3 platform in volts is refused."""
    values = np.array([s.values for s in chosen], dtype=float)
    point_units = [str(u).strip() for u in _values(parameters, "POINT", "UNITS", ["mm"])] or ["mm"]
    metre = _factor(path, number, kind, c3d_unit(point_units[0]), _LENGTH_M, "POINT:UNITS")
    if kind == 4:
        matrix = np.asarray(_values(parameters, "FORCE_PLATFORM", "CAL_MATRIX", np.zeros(0)), dtype=float)
        if matrix.ndim < 2 or matrix.shape[:2] != (6, 6) or matrix.reshape(6, 6, -1).shape[2] < number:
            raise _platform_refusal(path, number, kind, f"CAL_MATRIX of shape {list(matrix.shape)}: expected 6 x 6 "
                                                        "per platform")
        volts = np.array([[_factor(path, number, kind, s.unit, _TYPE_4_VOLTS, f"channel {s.label!r}")] for s in chosen])
        wrench = (matrix.reshape(6, 6, -1)[:, :, number - 1] @ (values * volts)) \
            * np.array([1, 1, 1, metre, metre, metre])[:, None]
        return wrench, FORCE_CHANNELS, []
    force_units = {s.unit for s in (chosen[:3] if kind == 1 else chosen)}
    if force_units != {"N"}:
        raise _platform_refusal(path, number, kind, f"force channels in {sorted(force_units)}: expected N (a type "
                                                    f"{kind} platform is converted from forces; calibrate its channels "
                                                    "before the import)")
    origin = _platform_column(np.asarray(_values(parameters, "FORCE_PLATFORM", "ORIGIN"), dtype=float), 3, number)
    if origin.size < 3:
        raise _platform_refusal(path, number, kind, f"ORIGIN has {origin.size} values: expected 3")
    if kind == 1:
        fx, fy, fz, px, py, tz = values
        px, py = (p * _factor(path, number, kind, s.unit, _LENGTH_M, f"{s.label!r}")
                  for p, s in ((px, chosen[3]), (py, chosen[4])))
        tz = tz * _factor(path, number, kind, chosen[5].unit, _MOMENT_N_M, f"free moment {chosen[5].label!r}")
        surface = origin[2] * metre
        wrench = np.array([fx, fy, fz, py * fz - surface * fy, surface * fx - px * fz, px * fy - py * fx + tz])
        return wrench, FORCE_CHANNELS, []
    fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = values
    forces = np.array([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4])
    a, b = origin[0] * metre, origin[1] * metre
    if a == 0 or b == 0:
        return forces, FORCE_CHANNELS[:3], [f"platform {number} (type 3): FORCE_PLATFORM:ORIGIN gives the sensors' "
                                            f"offsets a = {a:g} m, b = {b:g} m: the moments cannot be computed, "
                                            "Tx, Ty, Tz are left out"]
    moments = np.array([b * (fz1 + fz2 - fz3 - fz4), a * (-fz1 + fz2 + fz3 - fz4), b * (fx34 - fx12) + a * (fy14 - fy23)])
    return np.vstack([forces, moments]), FORCE_CHANNELS, []


def event_times(path: Path, times: np.ndarray) -> np.ndarray:
    """EVENT:TIMES as (2, events): minutes, seconds.

    The parameter is dimensioned (2, N) and stored column-major, so in the file each event's
    minutes precede its seconds.  Some writers (Vicon Nexus exports among BTK's samples) declare
    it one-dimensional, 2N long: the same bytes, which ezc3d then hands over flat."""
    if times.ndim == 1 and times.size % 2 == 0:
        return times.reshape(-1, 2).T
    if times.ndim == 2 and times.shape[0] == 2:
        return times
    raise _refuse(path, "EVENT:TIMES", f"of shape {list(times.shape)}: expected (2, events) minutes and seconds, "
                                       "or 2 x events values")


def _events(path: Path, parameters: dict) -> list[tuple[int, str, str]]:
    """EVENT:LABELS at EVENT:TIMES on the trial clock (frame 1 at 0 s, as the analog data's t0 is)."""
    used = _values(parameters, "EVENT", "USED", [0])
    count = int(used[0]) if len(used) else 0
    if not count:
        return []
    times = event_times(path, np.asarray(_values(parameters, "EVENT", "TIMES"), dtype=float))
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


def c3d_unit(text: str) -> str:
    """A C3D unit string in the spelling the importers know (``C3D_UNIT_SPELLINGS``), else as written."""
    return C3D_UNIT_SPELLINGS.get(text, text)


def offset_correction(parameters: dict, analogs: np.ndarray, offsets: np.ndarray, scales: np.ndarray,
                      general: float) -> np.ndarray:
    """What to add to ezc3d's analog values (channels, samples) to get (stored - OFFSET) x SCALE x GEN_SCALE.

    ezc3d reads integer data as signed 16-bit words and subtracts |OFFSET| (src/Channel.cpp,
    AnalogsInfo.cpp).  The standard (c3d.org, ANALOG:FORMAT): with FORMAT SIGNED (the default)
    words and OFFSET are signed, so a negative OFFSET is literal; with UNSIGNED, words and OFFSET
    are unsigned 16-bit values (a stored -32768 is 32768, -32752 is 32784).  The ``c3d``
    package reads both so.  Float data (POINT:SCALE < 0) are stored as they are: only the
    offset's reading differs."""
    unsigned = str(next(iter(_values(parameters, "ANALOG", "FORMAT", ["SIGNED"])), "SIGNED")).strip().upper() == "UNSIGNED"
    point_scale = np.asarray(_values(parameters, "POINT", "SCALE", [1.0]), dtype=float).ravel()
    integer_data = not (point_scale.size and point_scale[0] < 0)
    count = analogs.shape[0]
    offsets = offsets[:count]
    factors = scales[:count] * general
    meant = np.where(offsets < 0, offsets + INTEGER_WORDS, offsets) if unsigned else offsets
    correction = np.broadcast_to(((np.abs(offsets) - meant) * factors)[:, None], analogs.shape).copy()
    if unsigned and integer_data:
        # a word of 32768 or more was read as negative: 65536 x SCALE x GEN_SCALE too low
        with np.errstate(divide="ignore", invalid="ignore"):
            words = np.rint(analogs / factors[:, None] + np.abs(offsets)[:, None])
        correction += np.where((words < 0) & (factors[:, None] != 0), INTEGER_WORDS * factors[:, None], 0.0)
    return correction


@dataclass(frozen=True)
class C3dContents:
    """What one C3D file gives the importer."""

    signals: list[SourceSignal]  # the analog channels, then the chosen platform's computed Fx..Tz
    platform: Platforms
    events: list[tuple[int, str, str]]
    metadata: dict[str, str]
    notes: list[str]


def _analog_names(parameters: dict, count: int) -> tuple[list[str], list[str], list[str]]:
    """(labels, units, notes) of the ``count`` analog channels ezc3d read (ANALOG:USED).

    LABELS and UNITS may be longer than the channels (writers pad them: c3d.org's samples have
    32 labels for 16 channels) or hold empty entries: an empty or missing label is named by its
    position, ``analog N``; a repeated one gets ``#N``."""
    labels = [str(label).strip() for label in _values(parameters, "ANALOG", "LABELS")]
    units = [str(unit).strip() for unit in _values(parameters, "ANALOG", "UNITS")]
    notes = []
    if len(labels) > count:
        notes.append(f"ANALOG:LABELS has {len(labels)} entries for {count} channels (ANALOG:USED): "
                     f"the first {count} are the channels' labels")
    labels = (labels + [""] * count)[:count]
    unnamed = [i + 1 for i, label in enumerate(labels) if not label]
    labels = [label or f"analog {i + 1}" for i, label in enumerate(labels)]
    if unnamed:
        notes.append(f"channels {unnamed} have no label: named 'analog N' by their position")
    repeated = {label for label in labels if labels.count(label) > 1}
    labels = [f"{label} #{i + 1}" if label in repeated else label for i, label in enumerate(labels)]
    units = (units + [""] * count)[:count]
    respelled = sorted({(u, c3d_unit(u)) for u in units if c3d_unit(u) != u})
    notes += [f"ANALOG:UNITS {written!r} read as {meant}" for written, meant in respelled]
    return labels, [c3d_unit(u) for u in units], notes


def read_c3d_signals(path: Path, platform_number: int = 1) -> C3dContents:
    """The analog channels of one C3D file, force platform ``platform_number``'s wrench, events and notes."""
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
    if not (np.isfinite(rate) and rate > 0):
        raise _refuse(path, "ANALOG:RATE", f"{rate:g} Hz: expected a positive analog rate")
    count = analogs.shape[0]
    if offsets.size < count or scales.size < count:
        raise _refuse(path, "ANALOG", f"{offsets.size} OFFSET and {scales.size} SCALE values for {count} analog channels")
    analogs = analogs + offset_correction(parameters, analogs, offsets, scales, general)
    labels, units, notes = _analog_names(parameters, count)
    t0_ns = int(round(first_frame / point_rate * 1e9)) if point_rate > 0 else 0
    signals = [SourceSignal(label, unit, rate, analogs[i], t0_ns) for i, (label, unit) in enumerate(zip(labels, units))]
    metadata = {"source_format": "c3d", "source_files": path.name, "source_signals": ",".join(labels)}
    platform = _force_platform(path, parameters, signals, platform_number)
    if platform.chosen and platform_number != 1:
        metadata["source_force_platform"] = str(platform_number)
    return C3dContents(signals + platform.derived, platform, _events(path, parameters), metadata, notes + platform.notes)


# Analog channels that record something other than muscles, by label: not /emg unless mapped so.
_NOT_EMG = re.compile(r"switch|trigger|sync|accel|gonio|marker", re.IGNORECASE)


def default_topics(contents: C3dContents) -> tuple[dict, dict[str, str]]:
    """/force: the chosen platform; /emg: the other channels in volts, but footswitches, triggers and
    the platforms' channels; and why each channel left out of both is left out."""
    platform = contents.platform
    on_platform = {s.label for s in platform.chosen + platform.derived} | set(platform.reasons)
    reasons = dict(platform.reasons)
    emg = []
    for signal in contents.signals:
        if signal.label in on_platform:
            continue
        if _NOT_EMG.search(signal.label):
            reasons[signal.label] = "its label names no muscle (a switch, trigger or sensor): map it with --channel"
        elif signal.unit in VOLTAGE_UNITS:
            emg.append(signal.label)
        else:
            reasons[signal.label] = f"in {signal.unit or 'no unit'}, not a voltage: not EMG by default"
    return {"/force": platform.mapping, "/emg": emg}, reasons


def c3d_run(path: str | Path, options: CsvOptions = CsvOptions(), labels: RunLabels = RunLabels(),
            sidecar: Path | None = None, platform_number: int = 1) -> ImportedRun:
    """One run from a C3D file; labels from options, sidecar or the file name."""
    path = Path(path)
    contents = read_c3d_signals(path, platform_number)
    default, reasons = default_topics(contents)
    return signal_run(path, contents.signals, default, options, labels, _name_labels(path), contents.metadata, sidecar,
                      contents.events, reasons=reasons, notes=contents.notes)


def add_parser(formats):
    parser = formats.add_parser(FORMAT, help="C3D files (analog force platform and EMG channels), one run each")
    parser.add_argument("files", nargs="+", type=Path, help=".c3d files")
    parser.add_argument("--platform", type=int, default=1, metavar="N",
                        help="force platform whose wrench becomes /force (default 1; the others are left out)")
    add_mapping_arguments(parser, "channel")
    return parser


def runs(args, labels: RunLabels) -> list[ImportedRun]:
    options = mapping_options(args)
    return each_file(args, lambda i, path: c3d_run(path, options, labels, sidecar_of(args, i), args.platform))
