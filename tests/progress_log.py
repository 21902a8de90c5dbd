"""A :class:`~sphpose_cli.utils.progress.Progress` that records every call (for tests)."""

from __future__ import annotations


class ProgressLog:
    """Records ``("start", total, desc, done)``, ``("advance", n, status)``, ``("message", text)``,
    ``("close",)``; ``on_advance(count)`` (optional) is called after each advance with the
    number of advances so far (a test raises KeyboardInterrupt from it to simulate Ctrl-C)."""

    def __init__(self, on_advance=None):
        self.calls: list[tuple] = []
        self.on_advance = on_advance
        self.advances = 0

    def start(self, total, desc, done=0):
        self.calls.append(("start", total, desc, done))

    def advance(self, n=1, status=""):
        self.calls.append(("advance", n, status))
        self.advances += 1
        if self.on_advance is not None:
            self.on_advance(self.advances)

    def message(self, text):
        self.calls.append(("message", text))

    def close(self):
        self.calls.append(("close",))

    def of(self, kind: str) -> list[tuple]:
        return [c for c in self.calls if c[0] == kind]

    def done_per_stage(self) -> dict[str, int]:
        """Stage name → units done at its end (start's ``done`` + every advance)."""
        out, cur = {}, None
        for c in self.calls:
            if c[0] == "start":
                cur = c[2]
                out[cur] = c[3]
            elif c[0] == "advance" and cur is not None:
                out[cur] += c[1]
        return out
