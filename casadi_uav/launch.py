"""The process entry point of ``casadi-uav`` and ``python -m casadi_uav``.

:func:`main` installs the interrupt handlers (:func:`casadi_uav.interrupts.install`: SIGTERM
and SIGHUP act as Ctrl-C) before anything heavy is imported, then imports and runs the command
line (:func:`casadi_uav.cli.main`). So a Ctrl-C, SIGTERM or SIGHUP during the start-up (NumPy,
CasADi and the package take about half a second to import) ends the process like one during a
command: one line on stderr and exit status 130, 143 or 129, no traceback. This module and
the package's ``__init__`` import only the standard library, so the handlers are in place a
few milliseconds after the interpreter starts.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from . import interrupts

__all__ = ["main"]


def _quiet_streams() -> None:
    """Flush stdout and stderr; when that fails (a terminal gone after SIGHUP, a closed
    pipe), point them at /dev/null, so that the interpreter's exit prints no error."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, stream.fileno())
                os.close(devnull)
            except (OSError, ValueError, AttributeError):
                pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``casadi-uav`` as a process: interrupt handlers first, then the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: that of :func:`casadi_uav.cli.main`, or 128 + the signal number of
        an interrupt during the start-up.
    """
    status = None
    try:
        interrupts.install()
        # Imported here, after the handlers (tests/test_architecture.py, LAZY_INTERNAL): NumPy
        # and CasADi take about half a second, during which a Ctrl-C must be handled too.
        from . import cli

        status = cli.main(argv)
        interrupts.ignore()  # the command has ended: its exit is not interruptible
    except KeyboardInterrupt as exc:
        if status is None:
            status = interrupts.report(exc)
        # else the signal came once the command had ended (its results written, its lines
        # printed), before its exit was made uninterruptible: ignored, like one after it
    interrupts.ignore()
    _quiet_streams()
    return status
