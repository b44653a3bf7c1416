"""Progress: plain lines when not attached to a terminal, about ten per loop, ending at the total."""
import io

from pipeline.progress import progress


def test_plain_lines_are_throttled_and_end_at_total():
    stream = io.StringIO()
    assert list(progress(range(95), "grasp runs", stream=stream)) == list(range(95))
    lines = stream.getvalue().splitlines()
    assert lines[-1] == "fingergait: grasp runs: 95/95"
    assert 9 <= len(lines) <= 11
    assert lines[0] == "fingergait: grasp runs: 9/95"


def test_terminal_gets_a_bar_not_lines():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    assert list(progress([1, 2, 3], "fingertip", stream=stream)) == [1, 2, 3]
    assert "fingergait: fingertip" not in stream.getvalue()
    assert "fingertip" in stream.getvalue()  # tqdm's bar carries the description
