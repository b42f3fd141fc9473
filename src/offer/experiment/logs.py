"""What the libraries say goes to ``<out>/offer.log``, not to the terminal: orbax's log
(through absl) and the tracebacks that tensorstore's callbacks print when a write fails (a full
disk); only offer's own one-line messages belong on the terminal."""

from __future__ import annotations

import contextlib
import io
import logging
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from offer.experiment.manifest import LOG

LIBRARIES = ("absl", "asyncio")


class _LogStream(io.TextIOBase):
    """A text stream that appends to the log file, opened on the first write; a write that
    fails (the disk is full) is dropped."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def write(self, text: str) -> int:
        try:
            with open(self.path, "a") as fh:
                fh.write(text)
        except OSError:
            pass
        return len(text)


@contextlib.contextmanager
def logs_to(out: Path) -> Iterator[None]:
    """Send the libraries' logging to ``out/offer.log`` while the body runs."""
    handler = logging.FileHandler(out / LOG, delay=True)
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    libraries = [logging.getLogger(name) for name in LIBRARIES]
    before = [(lib.handlers[:], lib.propagate) for lib in libraries]
    raising, logging.raiseExceptions = logging.raiseExceptions, False  # a full disk: say nothing
    for lib in libraries:
        lib.handlers, lib.propagate = [handler], False
    failed = False
    try:
        yield
    except BaseException:
        failed = True
        raise
    finally:
        for lib, (handlers, propagate) in zip(libraries, before, strict=True):
            lib.handlers, lib.propagate = handlers, propagate
        if failed:  # asyncio reports the failed writes' futures later, when they are collected
            late = logging.getLogger("asyncio")
            late.handlers, late.propagate = [logging.StreamHandler(_LogStream(out / LOG))], False
        logging.raiseExceptions = raising
        with contextlib.suppress(OSError):  # a full disk: the log's last lines are lost
            handler.close()


class _WithoutClosedLoop(io.TextIOBase):
    """stderr, less the tracebacks ending in 'Event loop is closed' that tensorstore's callbacks
    print when they complete after orbax gave up on a failed write (they come later, from its
    threads, so no redirection around the write can catch them all). Each thread's text is
    taken line by line on its own, so a traceback that one thread prints while another writes
    (offer's one-line error) is still recognised whole; from any thread but the main one, the
    closed loop's own frames also open one (its head went to the log before the failure)."""

    HEAD = "Traceback (most recent call last):"
    END = "RuntimeError: Event loop is closed"
    FRAMES = ("self._check_closed()", "raise RuntimeError('Event loop is closed')")

    def __init__(self, stream: IO[str]) -> None:
        self.stream, self.lock = stream, threading.RLock()  # a signal handler may write too
        self.held: dict[int, list[str]] = {}
        self.partial: dict[int, str] = {}

    def _closed_loop(self, line: str) -> bool:
        """Whether ``line`` is one of the closed loop's frames (or its last line)."""
        text = line.strip()
        return text in (*self.FRAMES, self.END) or (
            text.startswith('File "') and 'asyncio/base_events.py"' in text
        )

    def _take(self, line: str, held: list[str], main: bool) -> None:
        """One whole line of one thread's text: held while it is part of a traceback, written
        out with it when the traceback ends otherwise than in the closed loop."""
        opens = line.startswith(self.HEAD) or (not held and not main and self._closed_loop(line))
        if not (opens or held):
            self.stream.write(line + "\n")
            return
        if opens and held:  # a new traceback: the one before it ends here, as it is
            self.stream.write("\n".join(held) + "\n")
            held.clear()
        held.append(line)
        if not line.startswith((" ", self.HEAD)):
            if line.strip() != self.END:
                self.stream.write("\n".join(held) + "\n")
            held.clear()

    def write(self, text: str) -> int:
        with self.lock:
            thread = threading.get_ident()
            main = threading.current_thread() is threading.main_thread()
            *lines, partial = (self.partial.pop(thread, "") + text).split("\n")
            held = self.held.pop(thread, [])
            for line in lines:
                self._take(line, held, main)
            if held:
                self.held[thread] = held
            if partial:
                self.partial[thread] = partial
        return len(text)

    def flush(self) -> None:
        with self.lock:
            thread = threading.get_ident()
            if thread not in self.held and thread in self.partial:
                self.stream.write(self.partial.pop(thread))
            self.stream.flush()


@contextlib.contextmanager
def quiet(out: Path) -> Iterator[None]:
    """While orbax reads or writes: what is printed to stderr (tracebacks from its threads'
    callbacks) goes to ``out/offer.log``; after a failure, such tracebacks that come later are
    dropped from stderr for the rest of the process."""
    try:
        with contextlib.redirect_stderr(_LogStream(out / LOG)):
            yield
    except Exception:
        if not isinstance(sys.stderr, _WithoutClosedLoop):
            sys.stderr = _WithoutClosedLoop(sys.stderr)
        raise
