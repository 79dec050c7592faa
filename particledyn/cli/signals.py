"""Signals: SIGINT, SIGTERM and SIGHUP end a command with one line and exit status 128 + N."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

__all__ = ["SIGNAL_NAMES", "Interrupted", "SignalGuard"]

#: The signals that stop a command (and, once it is over, end the process quietly).
SIGNAL_NAMES = ("SIGINT", "SIGTERM", "SIGHUP")


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP, raised in the main thread: a command ends as it does on Ctrl-C.

    A KeyboardInterrupt (a BaseException), so that no library's ``except Exception`` swallows it.

    Attributes:
        signum: The signal's number; the command exits with status 128 + signum.
        context: Where the command was (e.g. ``at step 40; run.rrd holds the 3 frames so far``).
    """

    def __init__(self, signum: int, context: str = ""):
        super().__init__(signum)
        self.signum = int(signum)
        self.context = context

    def __str__(self) -> str:
        what = "interrupted (Ctrl-C)" if self.signum == signal.SIGINT else f"stopped by {_signal_name(self.signum)}"
        return f"{what}{' ' + self.context if self.context else ''}"


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class SignalGuard:
    """Turns SIGINT, SIGTERM and SIGHUP into :class:`Interrupted` in the main thread while entered.

    A signal that the process was started ignoring stays ignored (``nohup`` ignores SIGHUP, a
    shell's background job SIGINT).

    Inside :meth:`deferred` (opening and closing a recording) a signal is only remembered, so a
    recording is never left half-written; it is raised when the block ends (``raise_pending``).
    ``received`` keeps the last signal even when a command caught it (``interact`` stops on
    Ctrl-C), so that the exit status still tells.
    """

    def __init__(self):
        self.received: int | None = None
        self.pending: int | None = None
        self._defer = 0
        self._saved = {}
        self._unraisable = None

    def _ignore_interrupted(self, unraisable) -> None:
        # A signal that lands in code whose exceptions Python ignores (an import lock's weakref
        # callback, a finalizer) would print "Exception ignored in ..." and a traceback; it is kept
        # in self.received instead, and check() raises it at the command's next check.
        if not isinstance(unraisable.exc_value, Interrupted):
            self._unraisable(unraisable)

    def __enter__(self) -> "SignalGuard":
        if threading.current_thread() is threading.main_thread():
            self._unraisable, sys.unraisablehook = sys.unraisablehook, self._ignore_interrupted
            for name in SIGNAL_NAMES:
                signum = getattr(signal, name, None)
                if signum is not None and signal.getsignal(signum) is not signal.SIG_IGN:  # nohup, `cmd &`
                    self._saved[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._saved.items():
            signal.signal(signum, handler)
        self._saved.clear()
        if self._unraisable is not None:
            sys.unraisablehook, self._unraisable = self._unraisable, None

    def _handle(self, signum, frame) -> None:
        self.received = signum
        if self._defer:
            self.pending = self.pending or signum
            return
        raise Interrupted(signum)

    def check(self) -> None:
        """Raises a signal that was received but did not end the command: one that landed inside an
        import, which a C extension turned into an ImportError and a library's optional import then
        swallowed (numpy does the first, several packages the second)."""
        if self.received is not None and not self._defer:
            raise Interrupted(self.received)

    def hold(self) -> None:
        """From now on signals are only remembered (the command is over and reporting)."""
        self._defer += 1

    @contextlib.contextmanager
    def deferred(self, *, raise_pending: bool = True):
        """Holds signals back for the block; raises the first one afterwards if ``raise_pending``."""
        self._defer += 1
        try:
            yield
        finally:
            self._defer -= 1
        if raise_pending and not self._defer and self.pending is not None:
            signum, self.pending = self.pending, None
            raise Interrupted(signum)
