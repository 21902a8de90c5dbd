"""Graceful Ctrl-C for long loops: the first SIGINT sets a flag the loop polls, the second one
interrupts at once."""

from __future__ import annotations

import signal
import threading


class StopFlag:
    """Set by SIGINT (first Ctrl-C); a second Ctrl-C raises KeyboardInterrupt at once."""

    def __init__(self):
        self.set = False
        self._old = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        if self.set:
            raise KeyboardInterrupt
        self.set = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
