"""The stderr filter that drops tensorstore's late 'Event loop is closed' tracebacks after a
failed checkpoint write, and nothing else, whatever another thread writes meanwhile."""

from __future__ import annotations

import io
import threading

import pytest

from offer.experiment.logs import _WithoutClosedLoop

CLOSED = [
    "Traceback (most recent call last):",
    '  File "/usr/lib/python3.11/asyncio/base_events.py", line 806, in call_soon_threadsafe',
    "    self._check_closed()",
    '  File "/usr/lib/python3.11/asyncio/base_events.py", line 519, in _check_closed',
    "    raise RuntimeError('Event loop is closed')",
    "RuntimeError: Event loop is closed",
]
OTHER = [*CLOSED[:-1], "ValueError: a real failure"]
ERROR = "offer: error: cannot write res/checkpoints/pg/3: No space left on device"
WAIT = 10.0  # seconds: a thread that raised fails the test instead of hanging it


def _in_thread(stream: _WithoutClosedLoop, lines: list[str]) -> None:
    """A thread writes the first half of ``lines``, the main thread ``ERROR``, the thread the
    rest."""
    before, after = threading.Event(), threading.Event()

    def body() -> None:
        for line in lines[:3]:
            stream.write(line + "\n")
        before.set()
        assert after.wait(WAIT)
        for line in lines[3:]:
            stream.write(line + "\n")

    thread = threading.Thread(target=body)
    thread.start()
    assert before.wait(WAIT)
    stream.write(ERROR + "\n")
    after.set()
    thread.join(WAIT)
    assert not thread.is_alive()


def _from_a_thread(stream: _WithoutClosedLoop, text: str) -> None:
    thread = threading.Thread(target=lambda: stream.write(text))
    thread.start()
    thread.join(WAIT)
    assert not thread.is_alive()


def test_a_closed_loop_traceback_from_another_thread_is_dropped_around_offers_error():
    """The failing CI run's order: a thread's traceback half printed, offer's one-line error
    from the main thread, the traceback's end: only the error line reaches stderr."""
    sink = io.StringIO()
    _in_thread(_WithoutClosedLoop(sink), CLOSED)
    assert sink.getvalue() == ERROR + "\n"


def test_any_other_traceback_is_kept_whole_beside_the_error():
    """A traceback that does not end in the closed loop is shown, each thread's lines whole."""
    sink = io.StringIO()
    _in_thread(_WithoutClosedLoop(sink), OTHER)
    assert sink.getvalue() == ERROR + "\n" + "\n".join(OTHER) + "\n"


def test_text_in_pieces_from_one_thread_passes_unchanged():
    """Plain text written in pieces (no newline at the end) passes through as written."""
    sink = io.StringIO()
    stream = _WithoutClosedLoop(sink)
    for piece in ("offer: ", "warning: a\nsecond ", "line"):
        stream.write(piece)
    stream.flush()
    assert sink.getvalue() == "offer: warning: a\nsecond line"


@pytest.mark.parametrize("start", [1, 3, 5], ids=["its-frames", "its-last-frame", "its-last-line"])
def test_the_tail_of_a_closed_loop_traceback_from_another_thread_is_dropped(start):
    """A traceback whose head went to the log (stderr redirected while orbax wrote) and whose
    tail comes after the failure: the tail is dropped too; the main thread's text passes, the
    same lines included."""
    sink = io.StringIO()
    stream = _WithoutClosedLoop(sink)
    _from_a_thread(stream, "\n".join(CLOSED[start:]) + "\n")
    mine = "  an indented line of offer's own\n" + "\n".join(CLOSED[start:]) + "\n"
    stream.write(mine)
    assert sink.getvalue() == mine


def test_a_thread_s_other_text_passes_and_a_new_traceback_ends_the_one_before():
    """From a thread: a warning with its indented source line passes; a traceback cut short by
    another's header is shown as it is, and the closed-loop one after it is dropped."""
    sink = io.StringIO()
    stream = _WithoutClosedLoop(sink)
    warning = "w.py:3: UserWarning: late\n  warnings.warn('late')\n"
    _from_a_thread(stream, warning)
    _from_a_thread(stream, "\n".join([*OTHER[:3], *CLOSED]) + "\n")
    assert sink.getvalue() == warning + "\n".join(OTHER[:3]) + "\n"
