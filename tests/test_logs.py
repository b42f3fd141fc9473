"""The stderr filter that drops tensorstore's late 'Event loop is closed' tracebacks after a
failed checkpoint write, and nothing else, whatever another thread writes meanwhile."""

from __future__ import annotations

import io
import threading

import pytest

from offer.experiment.logs import _WithoutClosedLoop

CLOSED = [
    "Traceback (most recent call last):",
    '  File "asyncio/base_events.py", line 806, in call_soon_threadsafe',
    "    self._check_closed()",
    '  File "asyncio/base_events.py", line 519, in _check_closed',
    "    raise RuntimeError('Event loop is closed')",
    "RuntimeError: Event loop is closed",
]
OTHER = [*CLOSED[:-1], "ValueError: a real failure"]
ERROR = "offer: error: cannot write res/checkpoints/pg/3: No space left on device"


def _in_thread(
    stream: _WithoutClosedLoop, lines: list[str], before: threading.Event, after: threading.Event
) -> None:
    """Write the first half of ``lines``, wait while the main thread writes, write the rest."""

    def body() -> None:
        for line in lines[:3]:
            stream.write(line + "\n")
        before.set()
        after.wait()
        for line in lines[3:]:
            stream.write(line + "\n")

    thread = threading.Thread(target=body)
    thread.start()
    before.wait()
    stream.write(ERROR + "\n")
    after.set()
    thread.join()


def test_a_closed_loop_traceback_from_another_thread_is_dropped_around_offers_error():
    """The failing CI run's order: a thread's traceback half printed, offer's one-line error
    from the main thread, the traceback's end: only the error line reaches stderr."""
    sink = io.StringIO()
    _in_thread(_WithoutClosedLoop(sink), CLOSED, threading.Event(), threading.Event())
    assert sink.getvalue() == ERROR + "\n"


def test_any_other_traceback_is_kept_whole_beside_the_error():
    """A traceback that does not end in the closed loop is shown, each thread's lines whole."""
    sink = io.StringIO()
    _in_thread(_WithoutClosedLoop(sink), OTHER, threading.Event(), threading.Event())
    assert sink.getvalue() == ERROR + "\n" + "\n".join(OTHER) + "\n"


def test_text_in_pieces_from_one_thread_passes_unchanged():
    """Plain text written in pieces (no newline at the end) passes through as written."""
    sink = io.StringIO()
    stream = _WithoutClosedLoop(sink)
    for piece in ("offer: ", "warning: a\nsecond ", "line"):
        stream.write(piece)
    stream.flush()
    assert sink.getvalue() == "offer: warning: a\nsecond line"


@pytest.mark.parametrize("start", [3, 5], ids=["from-its-code-lines", "its-last-line-alone"])
def test_the_tail_of_a_closed_loop_traceback_from_another_thread_is_dropped(start):
    """A traceback whose head went to the log (stderr redirected while orbax wrote) and whose
    tail comes after the failure: the tail is dropped too; the main thread's text passes."""
    sink = io.StringIO()
    stream = _WithoutClosedLoop(sink)
    thread = threading.Thread(target=lambda: stream.write("\n".join(CLOSED[start:]) + "\n"))
    thread.start()
    thread.join()
    stream.write("  an indented line of offer's own\n" + CLOSED[-1] + "\n")
    assert sink.getvalue() == "  an indented line of offer's own\n" + CLOSED[-1] + "\n"
