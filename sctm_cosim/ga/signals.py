"""SIGINT/SIGTERM while a run is going: finish the generation, keep its checkpoint, stop.

The first signal lets the current generation finish; the run then writes the checkpoint of
that (last complete) generation and raises ``GAInterrupted``.  A second signal abandons the
current generation at once (``Abandon``), and the checkpoint of the one before is kept.
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Any


class GAInterrupted(KeyboardInterrupt):
    """``run_ga`` stopped on SIGINT/SIGTERM; ``checkpoint`` holds the last complete generation."""

    def __init__(self, signal_name: str, generation: int | None, checkpoint: Path | None):
        self.signal_name = signal_name
        self.generation = generation
        self.checkpoint = checkpoint
        if generation is None:
            msg = f"GA interrupted by {signal_name} before generation 0 was complete; nothing to resume"
        elif checkpoint is None:
            msg = (f"GA interrupted by {signal_name} after generation {generation}; no checkpoint "
                   "path was given, so the run cannot be resumed")
        else:
            msg = (f"GA interrupted by {signal_name} after generation {generation}; checkpoint written "
                   f"to {checkpoint}; continue with run_ga(..., checkpoint={str(checkpoint)!r}, resume=True)")
        super().__init__(msg)


class Abandon(BaseException):
    """Raised by the signal handler on a second signal: drop the current generation."""


class SignalGuard:
    """SIGINT/SIGTERM/SIGHUP handling while a run runs (main thread only); restores the old handlers.

    ``critical`` (a checkpoint is being written: never raise) and ``abandonable`` (inside the
    generation loop: a second signal may raise ``Abandon``) are set by the run loop."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM) + ((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ())
    """SIGHUP too: a closed terminal ends the run as SIGTERM does, checkpoint kept (#20)."""

    def __init__(self) -> None:
        self.received: str | None = None
        self.count = 0
        self.critical = False
        self.abandonable = False
        self._old: dict[int, Any] = {}

    def stop_requested(self) -> bool:
        return self.received is not None

    def __enter__(self) -> SignalGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.getsignal(sig)
                signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.count += 1
        self.received = signal.Signals(signum).name
        if self.count == 1:
            print(f"sctm-cosim: {self.received} received: finishing the current generation, then writing "
                  "the checkpoint (send it again to stop sooner)", file=sys.stderr, flush=True)
        elif self.abandonable and not self.critical:
            raise Abandon()

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()
