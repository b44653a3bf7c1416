"""``fingergait import xdf``.

Written files: the published chunk format (tests/xdf_writer.py) with EMG on one device clock and
force and markers on another, each recorded with jitter and ClockOffset chunks.  Reference: the
known true times; after pyxdf's synchronisation and dejittering the topics must start together and
the markers fall on their samples, within a sample.  Real files: tests/data/xdf-example-files
(SOURCE.md).  Reference: pyxdf's own reading of each, values to the bit and times.
"""
from __future__ import annotations

import logging
import struct
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.import_xdf import xdf_run
from pipeline.importers import CsvOptions, RunLabels, write_runs
from pipeline.rawio import FORCE_CHANNELS, read_run
from pipeline.validate import validate_study

from conftest import run_cli
from lab_recordings import assert_same_grasp_analysis, demo_grasp_run, grip_device_metadata, run_grasp_stage
from xdf_writer import Stream, write_xdf

TRUE_START_S = 5000.0          # the recorder's clock at the first sample of both devices
EMG_CLOCK_AHEAD_S = 250.0      # device A's clock reads true + 250 s
FORCE_CLOCK_BEHIND_S = 37.5    # device B's clock reads true - 37.5 s
MARKS = [(1.128, "contact"), (2.914, "release")]  # true seconds from the start
EXAMPLES = Path(__file__).parent / "data" / "xdf-example-files"
CLOCK_RESET_BYTE = 541035      # clock_resets.xdf: the first Samples chunk after the sender's clock reset
ROTATE = RunLabels(subject="A", task="rotate", condition="real")


def _clock_offsets(stamps: np.ndarray, offset: float, rng) -> list[tuple[float, float]]:
    """One ClockOffset every 5 s of the device clock, measured with 50 us noise."""
    times = np.arange(stamps[0], stamps[-1] + 5.0, 5.0)
    return [(float(t), float(offset + rng.normal(0, 5e-5))) for t in times]


def write_recording(path, recording, emg_true_rate: float | None = None, force_true_rate: float | None = None,
                    seed: int = 0):
    """The demo run as LabRecorder records it; the headers declare the demo's rates, the devices sample
    at ``*_true_rate`` (default: the declared one)."""
    rng = np.random.default_rng(seed)
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    true_force = TRUE_START_S + np.arange(force.n_samples) / (force_true_rate or force.rate_hz)
    true_emg = TRUE_START_S + np.arange(emg.n_samples) / (emg_true_rate or emg.rate_hz)
    jitter = lambda n: rng.normal(0, 2e-4, n)  # noqa: E731 - 0.2 ms network jitter per stamp
    emg_stamps = true_emg + EMG_CLOCK_AHEAD_S + jitter(emg.n_samples)
    force_stamps = true_force - FORCE_CLOCK_BEHIND_S + jitter(force.n_samples)
    marker_stamps = np.array([TRUE_START_S + t for t, _ in MARKS]) - FORCE_CLOCK_BEHIND_S
    streams = [
        Stream(1, "Delsys EMG", "EMG", emg.rate_hz, "float32", list(emg.channels), ["mV", "mV"],
               emg_stamps, emg.data, _clock_offsets(emg_stamps, -EMG_CLOCK_AHEAD_S, rng)),
        Stream(2, "ATI Nano17", "Force", force.rate_hz, "double64", list(FORCE_CHANNELS), ["N"] * 3 + ["N*m"] * 3,
               force_stamps, force.data, _clock_offsets(force_stamps, FORCE_CLOCK_BEHIND_S, rng)),
        Stream(3, "Operator", "Markers", 0.0, "string", ["mark"], ["n/a"], marker_stamps, [m for _, m in MARKS],
               _clock_offsets(force_stamps, FORCE_CLOCK_BEHIND_S, rng)),
    ]
    write_xdf(path, streams)


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    return demo_grasp_run(tmp_path_factory.mktemp("demo"))


@pytest.fixture(scope="module")
def first_segment(tmp_path_factory) -> Path:
    """clock_resets.xdf up to its clock reset: one real segment of BioSemi at 93.2388 Hz, nominal 100 Hz."""
    data = (EXAMPLES / "clock_resets.xdf").read_bytes()
    length_bytes = data[CLOCK_RESET_BYTE]
    tag, stream_id = struct.unpack_from("<HI", data, CLOCK_RESET_BYTE + 1 + length_bytes)
    assert (tag, stream_id) == (3, 2)  # a Samples chunk of BioSemi: the cut falls between chunks
    path = tmp_path_factory.mktemp("real") / "clock_resets_first_segment.xdf"
    path.write_bytes(data[:CLOCK_RESET_BYTE])
    return path


def test_two_clocks_are_synchronised_within_a_sample(tmp_path, original):
    source = tmp_path / "sub-A_task-grasp_acq-rhythm_run-01.xdf"
    write_recording(source, original)
    before = source.read_bytes()
    imported = xdf_run(source, labels=RunLabels(metadata=grip_device_metadata(original)))
    [path] = write_runs(tmp_path / "study", [imported])
    assert source.read_bytes() == before
    recording = read_run(path)
    assert recording.defects == [] and validate_study(tmp_path / "study")[1] == []
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    # both devices started at the same true time: after synchronisation, within one EMG sample
    assert abs(emg.start_s - force.start_s) < 1 / emg.rate_hz
    assert (force.rate_hz, emg.rate_hz) == (original.signals["/force"].rate_hz, original.signals["/emg"].rate_hz)
    # the stamps keep the declared rates, so --rate auto chose them, and says so
    assert recording.metadata["source_rates"] == "Delsys EMG: nominal 1000 Hz; ATI Nano17: nominal 500 Hz"
    assert [n.split(" (")[0] for n in imported.notes] == ["stream 'Delsys EMG' at its nominal rate 1000 Hz",
                                                          "stream 'ATI Nano17' at its nominal rate 500 Hz"]
    np.testing.assert_array_equal(emg.data, original.signals["/emg"].data.astype(np.float32).astype(float))
    np.testing.assert_array_equal(force.data, original.signals["/force"].data)  # double64 stream
    assert [e.kind for e in recording.events] == [m for _, m in MARKS]
    for event, (t, _) in zip(recording.events, MARKS):
        assert abs(event.t_s - t) < 1 / force.rate_hz
    assert_same_grasp_analysis(recording, original)
    assert run_grasp_stage(tmp_path / "study", tmp_path / "out").is_file()


def test_without_synchronisation_the_clocks_would_be_far_apart(tmp_path, original):
    """The offsets are real: pyxdf unsynchronised puts the streams 287.5 s apart."""
    import pyxdf

    source = tmp_path / "rec.xdf"
    write_recording(source, original)
    streams, _ = pyxdf.load_xdf(str(source), synchronize_clocks=False, dejitter_timestamps=False)
    first = {s["info"]["name"][0]: s["time_stamps"][0] for s in streams}
    assert first["Delsys EMG"] - first["ATI Nano17"] == pytest.approx(EMG_CLOCK_AHEAD_S + FORCE_CLOCK_BEHIND_S, abs=1e-2)


# Devices off their nominal rate by the ratios real LabRecorder files show (issue 31: 250.204 Hz for a
# nominal 250, 128.072 Hz for 128): over the 31 s run the EMG drifts 25 ms (25 samples) off its nominal grid.
EMG_TRUE_HZ, FORCE_TRUE_HZ = 1000 * 250.204 / 250, 500 * 128.072 / 128


def test_devices_off_their_nominal_rate_are_written_at_the_rate_pyxdf_fits(tmp_path, original):
    import pyxdf

    source = tmp_path / "sub-A_task-grasp_acq-rhythm_run-01.xdf"
    write_recording(source, original, emg_true_rate=EMG_TRUE_HZ, force_true_rate=FORCE_TRUE_HZ)
    imported = xdf_run(source, labels=RunLabels(metadata=grip_device_metadata(original)))
    recording = read_run(write_runs(tmp_path / "study", [imported])[0])
    assert recording.defects == []
    fitted = {s["info"]["name"][0]: float(s["info"]["effective_srate"]) for s in pyxdf.load_xdf(str(source))[0]}
    force, emg = recording.signals["/force"], recording.signals["/emg"]
    # the rate written is pyxdf's fit to the last bit (the MCAP holds the double), within 10 ppm of the devices'
    # true rate (the clock offsets' 50 us noise moves pyxdf's clock fit by a few ppm), 800 ppm off the nominal one
    assert (emg.rate_hz, force.rate_hz) == (fitted["Delsys EMG"], fitted["ATI Nano17"])
    assert emg.rate_hz == pytest.approx(EMG_TRUE_HZ, rel=1e-5) and force.rate_hz == pytest.approx(FORCE_TRUE_HZ, rel=1e-5)
    assert recording.metadata["source_rates"] == (f"Delsys EMG: effective {fitted['Delsys EMG']!r} Hz (nominal 1000); "
                                                  f"ATI Nano17: effective {fitted['ATI Nano17']!r} Hz (nominal 500)")
    assert imported.notes[0].startswith(f"stream 'Delsys EMG' at its effective rate {emg.rate_hz:.10g} Hz, pyxdf's "
                                        "fit of its stamps (nominal 1000 Hz: sample ")
    # every sample at its true time (the nominal rate would put the last EMG sample 25 ms late)
    assert np.max(np.abs(emg.time - np.arange(emg.n_samples) / EMG_TRUE_HZ)) < 2.5e-4
    assert np.max(np.abs(force.time - np.arange(force.n_samples) / FORCE_TRUE_HZ)) < 2.5e-4
    np.testing.assert_array_equal(emg.data, original.signals["/emg"].data.astype(np.float32).astype(float))
    np.testing.assert_array_equal(force.data, original.signals["/force"].data)
    for event, (t, _) in zip(recording.events, MARKS):
        assert abs(event.t_s - t) < 2.5e-4


def test_rate_nominal_refuses_stamps_off_the_nominal_grid_naming_the_stream(tmp_path, original):
    source = tmp_path / "rec.xdf"
    write_recording(source, original, emg_true_rate=EMG_TRUE_HZ)
    with pytest.raises(InputError) as refused:
        xdf_run(source, labels=RunLabels(subject="A", task="grasp", condition="rhythm",
                                         metadata=grip_device_metadata(original)), rate="nominal")
    assert str(refused.value) == (f"{source}: stream 'Delsys EMG': sample 30992 is -25.128 ms off the nominal 1000 Hz "
                                  "grid (effective rate 1000.81 Hz): expected samples at the nominal rate (--rate "
                                  "effective writes the stream at its measured rate)")


def test_a_stream_that_drops_samples_must_keep_one_rate(tmp_path):
    """pyxdf leaves the stamps of a stream that declares can_drop_samples (video, HMDs) as recorded: the
    samples after 30 dropped frames lie on neither the nominal grid nor that of its effective rate."""
    rng = np.random.default_rng(7)
    true = 100.0 + np.arange(600) / 60.0
    kept = np.r_[0:300, 330:600]

    def write(path, frames, can_drop=True):
        stamps = true[frames] + rng.normal(0, 2e-4, frames.size)
        write_xdf(path, [Stream(1, "glove", "FSR", 60.0, "float32", ["thumb", "index"], ["V", "V"], stamps,
                                rng.uniform(0, 2, (frames.size, 2)), [(100.0, 0.0), (105.0, 0.0)], can_drop)])

    write(tmp_path / "dropped.xdf", kept)
    for rate in ("auto", "effective"):
        with pytest.raises(InputError, match=r"dropped\.xdf: stream 'glove': sample 299 is -262\.\d{3} ms off the "
                                             r"grid of its effective rate 56\.99\d* Hz \(nominal 60 Hz\): expected "
                                             r"samples at one rate$"):
            xdf_run(tmp_path / "dropped.xdf", labels=ROTATE, rate=rate)
    write(tmp_path / "whole.xdf", np.arange(600))  # the same stream without drops: on its nominal grid
    assert xdf_run(tmp_path / "whole.xdf", labels=ROTATE).metadata["source_rates"] == "glove: nominal 60 Hz"


def test_a_text_stream_is_not_data():
    """minimal.xdf's SendDataString has a nominal rate (10 Hz) but strings: refused as /fsr, read as events."""
    with pytest.raises(InputError, match=r"minimal\.xdf: stream 'SendDataString': channel_format 'string': a /fsr "
                                         r"stream needs numbers \(map a text stream to /events\)$"):
        xdf_run(EXAMPLES / "minimal.xdf", {"SendDataC": "/fsr", "SendDataString": "/fsr"}, labels=ROTATE)


def test_one_sample_has_no_effective_rate(tmp_path):
    write_xdf(tmp_path / "one.xdf", [Stream(1, "glove", "FSR", 60.0, "float32", ["thumb"], ["V"], np.array([100.0]),
                                            np.ones((1, 1)), [(100.0, 0.0)])])
    with pytest.raises(InputError, match=r"one\.xdf: stream 'glove': 1 sample, effective rate 0\.0: expected stamps "
                                         "pyxdf can fit a rate to$"):
        xdf_run(tmp_path / "one.xdf", labels=ROTATE, rate="effective")
    with pytest.raises(InputError, match=r"one\.xdf: signal 'thumb': 1 samples: expected at least 2$"):
        xdf_run(tmp_path / "one.xdf", labels=ROTATE)  # on the nominal grid, as one sample is


def _pyxdf_reading(path: Path) -> dict[str, dict]:
    import pyxdf

    streams, _ = pyxdf.load_xdf(str(path), synchronize_clocks=True, dejitter_timestamps=True)
    return {s["info"]["name"][0]: s for s in streams}


REAL_FILES = {  # file, --stream, --rate, the data stream, the marker stream, its rate, times within (s)
    "minimal": ("minimal.xdf", {"SendDataC": "/fsr", "StringMarker": "/events"}, "auto", "SendDataC",
                "SendDataString", "nominal", 1e-9),
    "empty_streams": ("empty_streams.xdf", {"data": "/fsr"}, "auto", "Data stream: test stream 0 counter", None,
                      "nominal", 1e-5),  # pyxdf fits 1.00000082 Hz: 9 samples on, 7.4 us from the nominal grid
    "empty_streams-effective": ("empty_streams.xdf", {"data": "/fsr"}, "effective",
                                "Data stream: test stream 0 counter", None, "effective", 1e-9),
    "clock_resets-first-segment": (None, {"EEG": "/fsr"}, "effective", "BioSemi", "MyMarkerStream", "effective",
                                   1e-9),
}


@pytest.mark.parametrize("case", REAL_FILES, ids=list(REAL_FILES))
def test_real_files_read_as_pyxdf_reads_them(tmp_path, first_segment, case):
    name, streams, rate, data_stream, marker_stream, chosen, within = REAL_FILES[case]
    source = EXAMPLES / name if name else first_segment
    imported = xdf_run(source, streams, labels=ROTATE, rate=rate)
    recording = read_run(write_runs(tmp_path / "study", [imported])[0])
    assert recording.defects == []
    reference = _pyxdf_reading(source)
    stream = reference[data_stream]
    [signal] = recording.signals.values()
    np.testing.assert_array_equal(signal.data, np.asarray(stream["time_series"]).astype(float))  # to the bit
    nominal = float(stream["info"]["nominal_srate"][0])
    assert signal.rate_hz == (nominal if chosen == "nominal" else stream["info"]["effective_srate"])
    stamps = stream["time_stamps"]
    np.testing.assert_allclose(signal.time, stamps - stamps[0], rtol=0, atol=within)
    assert recording.metadata["source_rates"] == (f"{data_stream}: nominal {nominal:g} Hz" if chosen == "nominal" else
                                                  f"{data_stream}: effective {signal.rate_hz!r} Hz (nominal {nominal:g})")
    assert imported.notes[0].startswith(f"stream {data_stream!r} at its {chosen} rate")
    if marker_stream:
        marks = reference[marker_stream]
        kept = [(t, m[0].strip()) for t, m in zip(marks["time_stamps"], marks["time_series"]) if m[0].strip()]
        assert [e.kind for e in recording.events] == [m for _, m in kept]
        np.testing.assert_allclose([e.t_s for e in recording.events], [t - stamps[0] for t, _ in kept], rtol=0,
                                   atol=3e-9)  # whole nanoseconds


def test_the_real_stream_off_its_nominal_rate_is_refused_under_rate_nominal(first_segment):
    with pytest.raises(InputError) as refused:
        xdf_run(first_segment, {"EEG": "/fsr"}, labels=ROTATE, rate="nominal")
    assert str(refused.value) == (
        f"{first_segment}: stream 'BioSemi': sample 12875 is 9336.307 ms off the nominal 100 Hz grid "
        "(effective rate 93.2388 Hz): expected samples at the nominal rate (--rate effective writes the stream at "
        "its measured rate)")


def test_auto_takes_an_effective_rate_only_as_far_off_as_a_clock_drifts(first_segment):
    """The BioSemi stream's fit reads 93.24 Hz for its nominal 100 (its samples are not all there):
    more than AUTO_DEVIATION off, so --rate auto refuses and names the option that accepts it."""
    with pytest.raises(InputError) as refused:
        xdf_run(first_segment, {"EEG": "/fsr"}, labels=ROTATE)
    assert str(refused.value) == (
        f"{first_segment}: stream 'BioSemi': effective rate 93.2388 Hz is 6.8% off the nominal 100 Hz: expected a "
        "clock's drift (within 5%; lost samples spread by the fit read so too): --rate effective writes the stream "
        "at its measured rate")


@pytest.mark.parametrize("rate", ["auto", "nominal", "effective"])
def test_a_clock_reset_is_refused_under_every_rate_naming_the_break(rate):
    """Two segments fitted at two rates fit no one grid, and the gap between them rests on clock offsets
    measured across the reset (import_xdf._one_segment): refused, whatever --rate says."""
    with pytest.raises(InputError) as refused:
        xdf_run(EXAMPLES / "clock_resets.xdf", {"EEG": "/fsr"}, labels=ROTATE, rate=rate)
    assert str(refused.value) == (
        f"{EXAMPLES / 'clock_resets.xdf'}: stream 'BioSemi': a break in the samples after sample 12875 (pyxdf finds 2 segments: "
        "12876 samples at 93.2388 Hz, then a 273.879 s gap and 14939 samples at 92.6736 Hz): expected one "
        "continuous recording")


def test_what_pyxdf_logs_prints_or_warns_becomes_notes_and_nothing_else(monkeypatch, caplog, capsys):
    """A stand-in for pyxdf.load_xdf says everything pyxdf can say (its warnings and errors, a traceback,
    a print, a Python warning) before pyxdf reads minimal.xdf, which itself warns once."""
    import pyxdf

    real_load = pyxdf.load_xdf

    def noisy_load(*args, **kwargs):
        log = logging.getLogger("pyxdf.pyxdf")
        log.warning("Stream %s: Clock offsets %s cannot be used for synchronization", 2, [0, 3])
        log.warning("Stream %s: Clock offsets %s cannot be used for synchronization", 2, [0, 3])
        try:
            struct.unpack("<d", b"")
        except struct.error:
            log.exception("Error reading chunk length")
        print("now reading")
        print("scanning\nforward", file=sys.stderr)
        warnings.warn("Mean of empty slice.", RuntimeWarning)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(pyxdf, "load_xdf", noisy_load)
    caplog.set_level(logging.DEBUG)
    with warnings.catch_warnings(record=True) as leaked:
        warnings.simplefilter("always")
        run = xdf_run(EXAMPLES / "minimal.xdf", {"SendDataC": "/fsr"}, labels=ROTATE)
    assert sorted(n for n in run.notes if n.startswith("pyxdf: ")) == sorted(
        ["pyxdf: Stream 2: Clock offsets [0, 3] cannot be used for synchronization", "pyxdf: Error reading chunk length",
         "pyxdf: now reading", "pyxdf: scanning", "pyxdf: forward", "pyxdf: Mean of empty slice.",
         "pyxdf: Stream 46202862: Segments and clock-segments differ"])
    assert capsys.readouterr() == ("", "") and leaked == [] and caplog.records == []
    assert logging.getLogger("pyxdf").propagate and logging.getLogger("pyxdf").handlers == []


def test_cli_keeps_pyxdf_off_the_terminal_and_says_the_rates(tmp_path, first_segment):
    """pyxdf warns on minimal.xdf and clock_resets.xdf ("Segments and clock-segments differ", on the
    terminal before): a warning is a note line of the report, a refusal one line per file."""
    result = run_cli("import", "xdf", str(EXAMPLES / "minimal.xdf"), str(first_segment), "--out", str(tmp_path),
                     "--task", "rotate", "--condition", "real", "--stream", "SendDataC=/fsr",
                     "--stream", "EEG=/fsr", "--rate", "effective", "--dry-run")
    assert result.returncode == 0 and result.stderr == "", result.stderr
    lines = result.stdout.splitlines()
    assert any(line.startswith("  note: stream 'SendDataC' at its effective rate 10") for line in lines)
    assert "  note: stream 'BioSemi' at its effective rate 93.23878871 Hz, pyxdf's fit of its stamps (nominal " \
           "100 Hz: sample 12875 is 9336.307 ms off its grid)" in lines
    assert "  /fsr: 8 channels at 93.23878871 Hz, 138.097 s from 0 s: ch1 [a.u.], ch2 [a.u.], ch3 [a.u.], ch4 [a.u.], " \
           "ch5 [a.u.], ch6 [a.u.], ch7 [a.u.], ch8 [a.u.]" in lines
    pyxdf_said = [line for line in lines if "Segments and clock-segments" in line]
    assert pyxdf_said == ["  note: pyxdf: Stream 46202862: Segments and clock-segments differ"]
    result = run_cli("import", "xdf", str(EXAMPLES / "clock_resets.xdf"), str(first_segment), "--out", str(tmp_path),
                     "--task", "rotate", "--subject", "A", "--condition", "real", "--stream", "EEG=/fsr")
    assert result.returncode != 0 and result.stdout == ""
    assert [line.split(": ")[1:3] for line in result.stderr.splitlines()] == [
        [str(EXAMPLES / "clock_resets.xdf"), "stream 'BioSemi'"], [str(first_segment), "stream 'BioSemi'"]]
    assert "a break in the samples" in result.stderr
    assert "effective rate 93.2388 Hz is 6.8% off the nominal 100 Hz" in result.stderr
    assert "clock-segments" not in result.stderr and "Traceback" not in result.stderr
    assert not list(tmp_path.rglob("*.mcap"))


def test_cli_maps_streams_by_name(tmp_path, original):
    source = tmp_path / "rec.xdf"
    write_recording(source, original)
    result = run_cli("import", "xdf", str(source), "--out", str(tmp_path / "study"), "--task", "rotate",
                     "--subject", "C", "--condition", "d65", "--meta", "object_diameter_mm=65",
                     "--stream", "Delsys EMG=/fsr", "--encoding", "protobuf", "--rate", "effective")
    assert result.returncode == 0, result.stderr
    recording = read_run(result.stdout.splitlines()[0])
    assert recording.defects == [] and sorted(recording.signals) == ["/force", "/fsr"]  # by name, and by type
    assert recording.signals["/fsr"].channels == original.signals["/emg"].channels
    np.testing.assert_array_equal(recording.signals["/fsr"].data, original.signals["/emg"].data.astype(np.float32))
    # --rate effective: the rate pyxdf fits, not the nominal 1000 Hz the stamps also keep
    emg_rate, force_rate = recording.signals["/fsr"].rate_hz, recording.signals["/force"].rate_hz
    assert emg_rate != 1000 and emg_rate == pytest.approx(1000, rel=1e-5)
    assert recording.metadata["source_rates"] == (f"Delsys EMG: effective {emg_rate!r} Hz (nominal 1000); "
                                                  f"ATI Nano17: effective {force_rate!r} Hz (nominal 500)")
    result = run_cli("import", "xdf", str(source), "--out", str(tmp_path / "other"), "--stream", "EMG=/nowhere")
    assert result.returncode != 0 and "--stream" in result.stderr and "Traceback" not in result.stderr


def test_a_unit_option_alone_keeps_the_stream_mapping():
    """--unit without --topic/--channel sets units inside the mapped topics (it used to drop --stream's
    mapping and send the channels to /fsr)."""
    [topic] = xdf_run(EXAMPLES / "minimal.xdf", {"SendDataC": "/emg"}, CsvOptions(units=("mV",)), ROTATE).topics
    assert (topic.topic, topic.units) == ("/emg", ("mV",) * 3)
    with pytest.raises(InputError, match="no topic of this import has"):
        xdf_run(EXAMPLES / "minimal.xdf", {"SendDataC": "/emg"}, CsvOptions(units=("ch1=mV", "ch2=mV", "ch3=mV", "thumb=mV")),
                ROTATE)
