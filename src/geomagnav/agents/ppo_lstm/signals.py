"""SIGINT / SIGTERM during training: note the signal, let the current update finish, stop cleanly."""

from __future__ import annotations

import signal
import threading
from types import TracebackType
from typing import Any


class StopSignals:
    """While entered, SIGINT and SIGTERM set :attr:`received` instead of interrupting.

    A second signal acts at once with the previous behaviour (the handlers are restored on the
    first). Off the main thread, where Python cannot install handlers, it does nothing.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        self.received = None
        if threading.current_thread() is not threading.main_thread():
            return self

        def handler(signum: int, _frame: Any) -> None:
            self.received = signum
            self._restore()

        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.getsignal(s)
            signal.signal(s, handler)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._restore()

    def _restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        self._old = {}

    @staticmethod
    def raise_for(signum: int) -> None:
        """Raise what signal ``signum`` stands for: ``KeyboardInterrupt`` (SIGINT) or
        ``SystemExit(128 + signum)``."""
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + int(signum))
