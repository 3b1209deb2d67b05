"""Termination signals as exceptions (clinterp._signals), each check in a fresh interpreter so
that pytest's own handlers are not touched. The end-to-end checks (no ``.part`` file left after
SIGTERM, SIGHUP, SIGQUIT, SIGINT, a hang-up of the process group) are in test_pipeline.py."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest


def _python(code: str) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r


def test_install_restore_and_nohup() -> None:
    """SIGTERM/SIGHUP/SIGQUIT raise Terminated with the shell's exit status; an ignored signal
    (nohup) stays ignored; restore() puts every previous handler back."""
    _python("""
        import os, signal
        from clinterp._signals import Terminated, install
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as nohup starts us
        old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGQUIT, signal.SIGINT)}
        restore = install()
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGHUP)  # ignored: nothing happens
        for sig, status in ((signal.SIGTERM, 143), (signal.SIGQUIT, 131)):
            try:
                os.kill(os.getpid(), sig)
                signal.sigtimedwait([], 0.1) if hasattr(signal, "sigtimedwait") else None
                raise AssertionError("no exception")
            except Terminated as exc:
                assert exc.signum == sig and exc.exit_status == status, exc
                assert exc.name == signal.Signals(sig).name
            # the clean-up may not be interrupted by a second signal
            assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGTERM)
            restore()  # the run ends: the handlers it found come back
            assert {s: signal.getsignal(s) for s in old} == old
            restore = install()  # a new run takes the signals again
        restore()
        assert {s: signal.getsignal(s) for s in old} == old
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
        import pickle
        e = pickle.loads(pickle.dumps(Terminated(15)))
        assert isinstance(e, KeyboardInterrupt) and e.signum == 15
    """)


@pytest.mark.kernel
def test_handlers_survive_the_opencl_runtime() -> None:
    """PoCL's LLVM replaces the C-level handlers of SIGQUIT (and others) when a context is
    created; the runtime puts Python's back, so SIGQUIT still cleans up after a kernel ran."""
    _python("""
        import os, signal, time
        import numpy as np
        from clinterp._signals import Terminated, install
        install()
        import clinterp
        s = clinterp.BSpline([0, 0, 1, 1], [0.0, 1.0], 1)
        assert float(s(0.5)) == 0.5  # context created, kernel built and run
        for sig in (signal.SIGQUIT, signal.SIGTERM, signal.SIGHUP):
            try:
                os.kill(os.getpid(), sig)
                time.sleep(2)
                raise AssertionError(f"{sig!r} did not raise")
            except Terminated as exc:
                assert exc.signum == sig
            install()
    """)
