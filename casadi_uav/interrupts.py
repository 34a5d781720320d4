"""Interrupt signals: SIGTERM and SIGHUP act as Ctrl-C (SIGINT), and sets of files hold them.

The process entry point of the command line (:mod:`casadi_uav.launch`) calls :func:`install`
before anything heavy is imported. From then on, in the main thread:

* SIGINT raises :class:`Interrupted` (a ``KeyboardInterrupt``, so every Ctrl-C path of the
  package also handles it), as Python's own handler would;
* SIGTERM and SIGHUP do whatever SIGINT's handler of the moment does: raise
  :class:`Interrupted` (with their own signal number), stop a running IPOPT solve through the
  joint solver's SIGINT handler (:mod:`casadi_uav.joint.solver`), or be held by a
  :class:`HeldSignals` block (a result set being written, :class:`casadi_uav.io.ResultSet`).

:class:`HeldSignals` records SIGINT, SIGTERM and SIGHUP during a block and delivers the first
one when the block ends, to the handler that was in place before (a library user's defaults
included: SIGTERM's default action still ends the process, after the block).

:func:`report` prints the one line of an interrupted command and returns its exit status,
128 + the signal number: 130 (SIGINT), 143 (SIGTERM), 129 (SIGHUP). A library user who never
calls :func:`install` keeps Python's handlers.

Only the standard library is imported here, so that the entry point can install the handlers
within a few milliseconds of the start.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["INTERRUPT_SIGNALS", "Interrupted", "HeldSignals", "install", "installed",
           "report", "exit_status", "describe", "ignore", "NOTHING_WRITTEN"]

#: The signals that interrupt a command (those of them this platform has).
INTERRUPT_SIGNALS: tuple[int, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
#: What :func:`report` says when nothing more specific is known: the commands write their
#: results only once they have them (the Monte-Carlo studies, which keep finished draws, say
#: how many they kept).
NOTHING_WRITTEN = "no result file was written or changed"

_WORDS = {signal.SIGINT: "interrupted"}
if hasattr(signal, "SIGTERM"):
    _WORDS[signal.SIGTERM] = "terminated (SIGTERM)"
if hasattr(signal, "SIGHUP"):
    _WORDS[signal.SIGHUP] = "hung up (SIGHUP)"

#: Interrupt signals received through the handlers of :func:`install`, in order (the first
#: one decides the exit status of a ``KeyboardInterrupt`` that does not carry its signal).
_RECEIVED: list[int] = []
_INSTALLED = False


class Interrupted(KeyboardInterrupt):
    """A signal (SIGINT, SIGTERM or SIGHUP) stopped the work.

    A ``KeyboardInterrupt``, so that every path that handles a Ctrl-C handles it the same way.

    Parameters
    ----------
    signum : int
        The signal, default SIGINT.
    detail : str
        What happened to the results (e.g. "the result set was completed first: 5 files
        written in F"); empty when nothing specific is known.
    """

    def __init__(self, signum: int = signal.SIGINT, detail: str = "") -> None:
        self.signum = int(signum)
        self.detail = detail
        super().__init__(f"{describe(signum)}: {detail}" if detail else describe(signum))


def describe(signum: int) -> str:
    """The word of the one-line message: "interrupted", "terminated (SIGTERM)", "hung up
    (SIGHUP)"."""
    return _WORDS.get(signum, f"stopped by signal {signum}")


def exit_status(signum: int) -> int:
    """The exit status of a command stopped by ``signum``: 128 + ``signum`` (130 SIGINT, 143
    SIGTERM, 129 SIGHUP)."""
    return 128 + int(signum)


def _raise_interrupted(signum: int, frame: Any) -> None:
    """SIGINT after :func:`install`: raise :class:`Interrupted` (records the signal)."""
    _RECEIVED.append(signum)
    raise Interrupted(signum)


def _as_ctrl_c(signum: int, frame: Any) -> None:
    """SIGTERM and SIGHUP after :func:`install`: do what SIGINT's current handler does."""
    _RECEIVED.append(signum)
    handler = signal.getsignal(signal.SIGINT)
    if handler is signal.SIG_IGN:
        return
    if callable(handler) and handler not in (signal.default_int_handler, _raise_interrupted):
        handler(signum, frame)  # e.g. the IPOPT stop flag, or a held result set
        return
    raise Interrupted(signum)


def install() -> None:
    """Make SIGINT, SIGTERM and SIGHUP interrupts of the command (module docstring).

    Called once by the process entry point (:func:`casadi_uav.launch.main`), in the main
    thread, before the heavy imports.

    Raises
    ------
    RuntimeError
        Outside the main thread (Python delivers signals to the main thread only).
    """
    global _INSTALLED
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError("interrupt handlers can only be installed in the main thread")
    signal.signal(signal.SIGINT, _raise_interrupted)
    for signum in INTERRUPT_SIGNALS:
        if signum != signal.SIGINT:
            signal.signal(signum, _as_ctrl_c)
    _INSTALLED = True


def installed() -> bool:
    """True once :func:`install` ran in this process."""
    return _INSTALLED


def ignore() -> None:
    """Ignore SIGINT, SIGTERM and SIGHUP from now on (main thread only; the entry point calls
    it once the command has ended, so that its exit cannot be interrupted into a traceback)."""
    if threading.current_thread() is threading.main_thread():
        for signum in INTERRUPT_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)


def report(exc: BaseException, stream: Any = None, fallback: str = "") -> int:
    """Print the one line of an interrupted command; return its exit status.

    The line is ``"<word>: <detail>"``, e.g. ``"terminated (SIGTERM): the result set was
    completed first: 5 files written in F"``. The signal is the one ``exc`` carries
    (:class:`Interrupted`, or one in its ``original`` attribute, as the Monte-Carlo study's
    interrupt has), else the first one received through :func:`install`'s handlers, else
    SIGINT. The detail is the one ``exc`` carries, or the message of a subclass of
    ``KeyboardInterrupt`` (e.g. the Monte-Carlo study's "3 finished draw(s) kept"), else
    :data:`NOTHING_WRITTEN`. After :func:`install`, further interrupt signals are ignored, so
    that a second Ctrl-C cannot turn the exit into a traceback.

    Parameters
    ----------
    exc : BaseException
        The ``KeyboardInterrupt`` that ended the command.
    stream : file, optional
        Where the line goes (default ``sys.stderr``); an error writing it (a terminal gone
        after SIGHUP) is ignored.
    fallback : str
        The detail when ``exc`` carries none: what the command committed before the signal
        (:meth:`casadi_uav.output.Journal.describe`); empty: :data:`NOTHING_WRITTEN`.

    Returns
    -------
    int
        128 + the signal number.
    """
    if _INSTALLED:
        ignore()
    original = getattr(exc, "original", None)  # e.g. what stopped a Monte-Carlo study
    if isinstance(exc, Interrupted):
        signum, detail = exc.signum, exc.detail
    else:
        signum = original.signum if isinstance(original, Interrupted) else (
            _RECEIVED[0] if _RECEIVED else signal.SIGINT)
        detail = "" if type(exc) is KeyboardInterrupt else str(exc)
    line = f"{describe(signum)}: {detail or fallback or NOTHING_WRITTEN}"
    try:
        print(line, file=stream if stream is not None else sys.stderr, flush=True)
    except (OSError, ValueError):  # no terminal any more (SIGHUP), or a closed stream
        pass
    return exit_status(signum)


def _deliver(signum: int, handler: Any, detail: str) -> None:
    """Act on a held ``signum`` as ``handler`` (the handler before the hold) would have."""
    if handler in (signal.default_int_handler, _raise_interrupted, _as_ctrl_c):
        if _INSTALLED:
            _RECEIVED.append(signum)
        raise Interrupted(signum, detail)
    if handler is signal.SIG_DFL:
        signal.raise_signal(signum)  # the default action (ends the process)
        return
    if callable(handler):  # an enclosing hold, or a handler of the user's
        handler(signum, None)


class HeldSignals:
    """Hold SIGINT, SIGTERM and SIGHUP during a block; deliver the first one at its end.

    Inside the block a signal is only recorded (in :attr:`pending`; ``on_signal`` is called
    with it and may raise to end the block early). When the block ends without an exception,
    the previous handlers are put back and the first recorded signal is delivered as they
    would have handled it: Python's or :func:`install`'s SIGINT handler, and
    :func:`install`'s SIGTERM/SIGHUP handler, raise :class:`Interrupted` with :attr:`detail`;
    a default action (SIG_DFL) is carried out; an enclosing hold records it. When the block
    raises, the handlers are put back and the exception propagates (the held signal is
    dropped: the command ends anyway). Ignored signals stay ignored. Outside the main
    thread, where Python delivers no signal, it does nothing.

    Parameters
    ----------
    detail : str
        What the raised :class:`Interrupted` says happened; may be changed inside the block.
    on_signal : callable, optional
        Called with each recorded signal number, inside the signal handler.
    deliver : bool
        False: never deliver the recorded signals (for the clean-up after a first interrupt,
        which already decides how the command ends).
    """

    def __init__(self, detail: str = "", on_signal: Callable[[int], None] | None = None,
                 deliver: bool = True) -> None:
        self.detail = detail
        self.on_signal = on_signal
        self.deliver = deliver
        self.pending: list[int] = []
        self._previous: dict[int, Any] = {}

    def _record(self, signum: int, frame: Any) -> None:
        self.pending.append(signum)
        if self.on_signal is not None:
            self.on_signal(signum)

    def __enter__(self) -> HeldSignals:
        self.pending = []
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            for signum in INTERRUPT_SIGNALS:
                handler = signal.getsignal(signum)
                if handler is signal.SIG_IGN or handler is None:
                    continue
                self._previous[signum] = signal.signal(signum, self._record)
        return self

    def release(self, deliver: bool = True) -> None:
        """Put the previous handlers back; then, if ``deliver``, deliver the first recorded
        signal (class docstring). ``__exit__`` calls it (``deliver`` when no exception)."""
        previous, self._previous = self._previous, {}
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if deliver and self.pending and self.pending[0] in previous:
            _deliver(self.pending[0], previous[self.pending[0]], self.detail)

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        self.release(deliver=self.deliver and exc_type is None)
        return False
