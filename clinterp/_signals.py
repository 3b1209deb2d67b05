"""Termination signals as exceptions, so that every way out but SIGKILL removes temporary files.

The command (and each worker process of the many-files mode) turns SIGTERM, SIGHUP and SIGQUIT
into :class:`Terminated`, a :class:`KeyboardInterrupt`: the handlers that remove a ``.part``
file on an interrupt then run for these signals too. A signal that the parent set to be ignored
(``nohup`` ignores SIGHUP) stays ignored.

PoCL's LLVM installs its own C-level handlers for these signals (and SIGINT, SIGXFSZ, ...) when
an OpenCL context is created, behind Python's back: afterwards SIGQUIT was ignored, while
:func:`signal.getsignal` still named the Python handler.
:func:`reassert`, called by :class:`clinterp.engine.Runtime` after it creates a context, puts
back whatever Python handler (or ``SIG_IGN``) each of them had.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["TERMINATING", "Terminated", "install", "reassert"]

#: signals that end the command cleanly (128 + the number is the exit status)
TERMINATING: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, name)
)


class Terminated(KeyboardInterrupt):
    """A termination signal, raised where the program is so that temporary files are removed.

    Parameters
    ----------
    signum : int
        The signal number.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = int(signum)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.signum,))

    @property
    def name(self) -> str:
        """The signal's name, e.g. ``"SIGHUP"``."""
        try:
            return signal.Signals(self.signum).name
        except ValueError:  # pragma: no cover - every caught signal has a name
            return f"signal {self.signum}"

    @property
    def exit_status(self) -> int:
        """The shell's convention: 128 + the signal number."""
        return 128 + self.signum


#: signals set to SIG_IGN by :func:`_raise` (not by the parent): :func:`install` may take them
_ignored_here: set[int] = set()


def _raise(signum: int, frame: Any) -> None:
    # the first signal starts the clean-up; a second one (the parent's SIGTERM after a hang-up
    # or a Ctrl-C of the whole process group) must not interrupt it half-way: only SIGKILL can
    for sig in (*TERMINATING, signal.SIGINT):
        signal.signal(sig, signal.SIG_IGN)
        _ignored_here.add(int(sig))
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def install() -> Callable[[], None]:
    """Make :data:`TERMINATING` raise :class:`Terminated` (SIGINT: :class:`KeyboardInterrupt`,
    as usual).

    Only the main thread can set handlers; elsewhere (the command run from a thread) this does
    nothing. Signals that are ignored already stay ignored (unless a previous termination here
    set that). After the first of them, the others are ignored until the next :func:`install`,
    so that the clean-up runs to its end.

    Returns
    -------
    callable
        Puts the previous handlers back (the command calls it on its way out).
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    before = {sig: signal.getsignal(sig) for sig in (*TERMINATING, signal.SIGINT)}

    def restore() -> None:
        for sig, handler in before.items():
            if handler is not None:
                signal.signal(sig, handler)
                _ignored_here.discard(int(sig))

    for sig in (*TERMINATING, signal.SIGINT):
        if signal.getsignal(sig) == signal.SIG_IGN and int(sig) not in _ignored_here:
            continue
        signal.signal(sig, _raise)
        _ignored_here.discard(int(sig))
    return restore


#: signals whose C-level handler PoCL's LLVM replaces when a context is created
_STOLEN: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name)
    for name in ("SIGHUP", "SIGINT", "SIGQUIT", "SIGTERM", "SIGUSR1", "SIGUSR2", "SIGXCPU",
                 "SIGXFSZ")
    if hasattr(signal, name)
)


def reassert() -> None:
    """Re-install, at the C level, the Python handler (or ``SIG_IGN``) of each signal that an
    OpenCL runtime may have taken over; ``SIG_DFL`` ones are left alone (``faulthandler`` and
    the like live there). Main thread only; elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in _STOLEN:
        handler = signal.getsignal(sig)
        if handler == signal.SIG_IGN or callable(handler):
            signal.signal(sig, handler)
