"""Stopping on Ctrl-C (SIGINT) and SIGTERM within a second, whatever stage is running.

Python runs its signal handlers only between bytecodes of the main thread, so a handler alone
cannot stop native work (refinement, simulation, assembly run in Rust without the GIL) nor
survive a library that catches exceptions (USD's plugin loading prints a ``KeyboardInterrupt``
and carries on). So, while :func:`handling` is active:

- the handler raises :class:`fracref.errors.Interrupted` in the main thread;
- Python's C-level handler also writes the signal number to a wakeup socket, which a watcher
  thread reads at once, even while the main thread is inside native code: it sets the native
  cancel flag (``fracref._core.cancel_request``), so the running loop returns and raises
  ``KeyboardInterrupt``, and every atomic writer refuses to commit from then on;
- until the block ends, the watcher re-delivers the signal every half second, in case something
  swallowed the exception; :func:`deferred` holds the exception back over code that must not be
  cut in the middle (importing USD).

On leaving, the handlers are restored, temporaries an interrupted cleanup left are removed, and
:attr:`Handling.signum` says which signal (if any) arrived.
"""

from __future__ import annotations

import _thread
import contextlib
import signal
import socket
import threading
from collections.abc import Iterator

from ..errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)
REDELIVER_SECONDS = 0.5
_current: Handling | None = None


class Handling:
    """The state of one :func:`handling` block."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.armed = True
        self.finished = False
        self.done = threading.Event()

    def record(self, signum: int) -> None:
        from .. import _core

        if self.signum is None:
            self.signum = signum
        _core.cancel_request()

    def handler(self, signum: int, frame: object) -> None:  # noqa: ARG002 - signal handler signature
        self.record(signum)
        if self.armed:
            raise Interrupted(self.signum or signum)

    def disarm(self) -> None:
        """Stop raising (the run is unwinding); later signals are only recorded."""
        self.armed = False
        self.finished = True
        self.done.set()

    def watch(self, sock: socket.socket) -> None:
        while True:
            try:
                data = sock.recv(64)
            except OSError:
                return
            if not data:
                return
            got = [b for b in data if b in SIGNALS]
            if not got:
                continue
            self.record(got[0])
            while not self.done.wait(REDELIVER_SECONDS):
                if self.armed:
                    _thread.interrupt_main(self.signum or got[0])
            return


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold a signal's exception until the block ends (it is still recorded, and native work
    still sees the cancel flag). For code that must not see an exception in the middle, such as
    importing USD, whose plugin loader prints the traceback of an interrupted import and goes
    on with a half-loaded module."""
    state = _current
    if state is None or not state.armed:
        yield
        return
    state.armed = False
    try:
        yield
    finally:
        state.armed = not state.finished
    if state.signum is not None and state.armed:
        raise Interrupted(state.signum)


@contextlib.contextmanager
def handling() -> Iterator[Handling]:
    """Handle SIGINT and SIGTERM in the block (main thread only; elsewhere a no-op)."""
    from .. import _core
    from ..atomic import remove_temporaries

    state = Handling()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    _core.cancel_reset()
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    for s in SIGNALS:
        signal.signal(s, state.handler)
    watcher = threading.Thread(target=state.watch, args=(reader,), name="fracref-signals", daemon=True)
    watcher.start()
    global _current
    _current = state
    try:
        yield state
    finally:
        _current = None
        state.disarm()
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        signal.set_wakeup_fd(old_fd)
        writer.close()  # ends the watcher's recv
        watcher.join(timeout=1.0)
        reader.close()
        remove_temporaries()
        _core.cancel_reset()
