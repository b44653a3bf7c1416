"""read_run's JSON sample blocks against an independent reader: the mcap library's
``iter_messages`` plus the standard library's strict ``json.loads``.

The reference refuses what the contract refuses (NaN/Infinity tokens, invalid JSON,
samples that are not numbers or null, ragged or missing columns) and turns null into
NaN; every block it accepts must come out of read_run with bit-identical values, and
every block it refuses must be refused by read_run too.  Cases: the demo study as
``fingergait demo-data`` writes it, and blocks drawn by hypothesis in several JSON
spellings (orjson's compact text, json.dumps with spaces, exponents, integers, -0.0,
keys in any order, hand-spelled numbers at the edge of the JSON grammar).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from pipeline import demo_grasp
from pipeline.layout import run_path
from pipeline.rawio import SAMPLE_BLOCK, RunWriter, read_run

from conftest import T0_NS, rotate_metadata

CHANNELS = ("thumb", "index", "middle", "ring")


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def reference_block(payload: bytes) -> np.ndarray | None:
    """(samples, channels) of one SampleBlock per the contract, or None if the contract refuses it."""
    try:
        body = json.loads(payload, parse_constant=_refuse_constant)
    except ValueError:
        return None
    data = body.get("data") if isinstance(body, dict) else None
    channels = body.get("channels") if isinstance(body, dict) else None
    if (type(data) is not list or type(channels) is not list or len(data) != len(channels)
            or not all(type(column) is list for column in data) or len({len(column) for column in data}) != 1):
        return None
    if not all(type(value) in (int, float, type(None)) for column in data for value in column):
        return None
    # JSON has no infinity token: an infinite float is a number beyond float64 (1e400), which a
    # sample cannot be (the contract writes non-finite samples as null); read_run refuses it too.
    if any(type(value) is float and math.isinf(value) for column in data for value in column):
        return None
    return np.array([[math.nan if v is None else float(v) for v in column] for column in data]).T.reshape(
        len(data[0]), len(data))


def reference_topics(path) -> dict[str, np.ndarray]:
    """Every JSON sample-block topic of a file, blocks in log-time order, stacked (no gaps expected)."""
    blocks: dict[str, list] = {}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            if schema is not None and schema.name == SAMPLE_BLOCK:
                blocks.setdefault(channel.topic, []).append(reference_block(message.data))
    assert all(b is not None for parts in blocks.values() for b in parts)
    return {topic: np.concatenate(parts) for topic, parts in blocks.items()}


@pytest.fixture(scope="module")
def demo_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    demo_grasp.write(root, 0)
    return root


def _demo_runs(root, subjects=None):
    runs = sorted(root.rglob("*.mcap"))
    return [p for p in runs if subjects is None or p.name.split("_")[0][4:] in subjects]


def _check_run_against_reference(path) -> None:
    recording = read_run(path)
    assert recording.errors == []
    expected = reference_topics(path)
    assert sorted(expected) == sorted(recording.signals)
    for topic, data in expected.items():
        assert np.array_equal(recording.signals[topic].data, data, equal_nan=True), (path.name, topic)


def test_demo_runs_read_as_mcap_and_json_loads_read_them(demo_study):
    runs = _demo_runs(demo_study, {"A"})
    assert len(runs) == 12
    for path in runs:
        _check_run_against_reference(path)


@pytest.mark.slow
def test_every_demo_run_reads_as_mcap_and_json_loads_read_it(demo_study):
    for path in _demo_runs(demo_study):
        _check_run_against_reference(path)


# --------------------------------------------------------------------------- drawn blocks

finite = st.floats(allow_nan=False, allow_infinity=False)
samples = st.one_of(finite, finite, finite, st.integers(-(2**63), 2**63 - 1), st.none(), st.just(-0.0),
                    st.sampled_from([float("nan"), float("inf"), -float("inf"), True, False, "1.5"]))
# Number spellings at the edge of the JSON grammar; the ones JSON forbids must be refused.
spellings = st.sampled_from(["1E+05", "1e-7", "-0", "0.5e1", "10", "-0.0", "123456789012345678901234567890",
                             "1e400", "+1", ".5", "1.", "01", "-01", "1.e5", "0x10", "1_0", "NaN", "Infinity",
                             "-Infinity", "nan", "inf", "1e", "--1", "1 2", "true", "null", '"1"', "[1]", "{}"])


@st.composite
def spelled_blocks(draw):
    """A SampleBlock payload: numbers drawn as values or spelled by hand, in one of several JSON layouts."""
    n_channels = draw(st.integers(1, 4))
    n_samples = draw(st.integers(1, 6))
    columns = [[draw(samples) for _ in range(n_samples)] for _ in range(n_channels)]
    header = {"t0": T0_NS, "rate_hz": 50.0, "channels": list(CHANNELS[:n_channels]), "units": ["V"] * n_channels}
    if draw(st.booleans()):
        # hand-spelled text for one sample, every other sample as json writes it
        column, row = draw(st.integers(0, n_channels - 1)), draw(st.integers(0, n_samples - 1))
        texts = [[json.dumps(v, allow_nan=True) for v in c] for c in columns]
        texts[column][row] = draw(spellings)
        data = "[" + ",".join("[" + ",".join(c) + "]" for c in texts) + "]"
        return ("{" + ",".join(f"{json.dumps(k)}:{json.dumps(v)}" for k, v in header.items())
                + f',"data":{data}}}').encode()
    body = {**header, "data": columns}
    keys = draw(st.permutations(sorted(body)))
    separators = draw(st.sampled_from([(",", ":"), (", ", ": "), (" ,", " : ")]))
    return json.dumps({k: body[k] for k in keys}, allow_nan=True, separators=separators).encode()


@settings(max_examples=400, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(payload=spelled_blocks())
def test_drawn_blocks_are_read_or_refused_as_the_reference_does(tmp_path, payload):
    path = run_path(tmp_path, "A", "rotate", "d65", 1)
    with RunWriter(path, compression="none") as writer:
        writer.metadata(rotate_metadata("A", "d65", 1))
        writer.raw_message("/fsr", payload, T0_NS)
    recording = read_run(path)
    expected = reference_block(payload)
    if expected is None:
        assert "/fsr" not in recording.signals, payload
        assert any(d.where.startswith("/fsr") for d in recording.errors), payload
    else:
        assert np.array_equal(recording.signals["/fsr"].data, expected, equal_nan=True), payload
