"""SIGINT/SIGTERM while a run is going: finish the generation, keep its checkpoint, stop.

The first signal lets the current generation finish if it does within ``GRACE_S``; the run then
writes the checkpoint of that (last complete) generation and raises ``GAInterrupted``.  A
generation that takes longer, and any generation on a second signal, is abandoned
(``Abandon``): the checkpoint of the one before is kept, and a resume evaluates it again.  So a
run answers a signal within about a second however long its generations are.
"""

from __future__ import annotations

import logging
import signal
import threading
from pathlib import Path
from typing import Any


log = logging.getLogger(__name__)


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

    GRACE_S = 1.0
    """How long the first signal lets the current generation go on before abandoning it."""

    def __init__(self) -> None:
        self.received: str | None = None
        self._signum: int | None = None
        self._timer: threading.Thread | None = None
        self._stopped = threading.Event()
        self._lock = threading.Lock()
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
            log.warning("%s received: finishing the current generation if it ends within %g s (else "
                        "abandoning it), then writing the checkpoint", self.received, self.GRACE_S)
            self._signum = signum
            self._timer = threading.Thread(target=self._grace, name="sctm-signal-grace", daemon=True)
            self._timer.start()
        elif self.abandonable and not self.critical:
            raise Abandon()

    def _grace(self) -> None:
        """After GRACE_S, signal the main thread again (every 0.1 s, until the run stops) as if
        the user had: the handler abandons the generation where that is allowed."""
        main = threading.main_thread().ident
        wait = self.GRACE_S
        while not self._stopped.wait(wait):
            with self._lock:
                if self._stopped.is_set() or main is None or self._signum is None:
                    return
                signal.pthread_kill(main, self._signum)
            wait = 0.1

    def __exit__(self, *exc: object) -> None:
        with self._lock:   # no signal from the grace thread once the old handlers are back
            self._stopped.set()
        if self._timer is not None:
            self._timer.join()
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()
